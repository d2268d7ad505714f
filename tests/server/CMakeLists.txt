# The job store against real SQLite files, each test in its own temporary directory.
add_executable(store_test job_store_test.cc study_store_test.cc)
target_link_libraries(store_test PRIVATE granq_store GTest::gtest_main granq_warnings)
gtest_discover_tests(store_test)

add_executable(scheduler_test
  data_dir_test.cc
  fair_queue_test.cc
  feed_waiter_test.cc
  log_test.cc
  slurm_text_test.cc
  store_writer_test.cc
  stream_slots_test.cc)
target_link_libraries(scheduler_test PRIVATE granq_server_lib granq_warnings GTest::gtest_main)
gtest_discover_tests(scheduler_test)

# The live telemetry fan-out on its own, with reader threads.
add_executable(telemetry_hub_test telemetry_hub_test.cc)
target_link_libraries(telemetry_hub_test PRIVATE granq_server_lib granq_warnings GTest::gtest_main)
gtest_discover_tests(telemetry_hub_test)

# JobManager in-process, each test with its own temporary data dir and small runs compared with
# the engine (tests/service/engine_rows.h); ownership through SimulationService on an
# in-process gRPC channel.
add_executable(job_manager_test job_manager_test.cc)
target_include_directories(job_manager_test PRIVATE ${PROJECT_SOURCE_DIR}/tests/service)
target_link_libraries(job_manager_test PRIVATE granq_server_lib granq_spec granq_engine granq_proto
                      gRPC::grpc++ granq_warnings GTest::gtest_main)
gtest_discover_tests(job_manager_test PROPERTIES TIMEOUT 300)

# Studies in JobManager in-process (quotas, cancel, results, idempotency, restart) and their
# ownership through SimulationService on an in-process gRPC channel.
add_executable(study_manager_test study_manager_test.cc)
target_link_libraries(study_manager_test PRIVATE granq_server_lib granq_spec granq_proto
                      gRPC::grpc++ granq_warnings GTest::gtest_main)
gtest_discover_tests(study_manager_test PROPERTIES TIMEOUT 300)
