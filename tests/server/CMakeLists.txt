# The job store against real SQLite files, each test in its own temporary directory.
add_executable(store_test job_store_test.cc)
target_link_libraries(store_test PRIVATE granq_store GTest::gtest_main granq_warnings)
gtest_discover_tests(store_test)

add_executable(scheduler_test
  data_dir_test.cc
  fair_queue_test.cc
  feed_waiter_test.cc
  log_test.cc
  store_writer_test.cc
  stream_slots_test.cc)
target_link_libraries(scheduler_test PRIVATE granq_server_lib granq_warnings GTest::gtest_main)
gtest_discover_tests(scheduler_test)
