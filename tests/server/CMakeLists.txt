# The job store against real SQLite files, each test in its own temporary directory.
add_executable(store_test job_store_test.cc)
target_link_libraries(store_test PRIVATE granq_store GTest::gtest_main granq_warnings)
gtest_discover_tests(store_test)

add_executable(scheduler_test fair_queue_test.cc store_writer_test.cc)
target_link_libraries(scheduler_test PRIVATE granq_server_lib granq_warnings GTest::gtest_main)
gtest_discover_tests(scheduler_test)
