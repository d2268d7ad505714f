add_executable(spec_test spec_test.cc)
target_link_libraries(spec_test PRIVATE granq_spec GTest::gtest_main granq_warnings)
target_compile_definitions(spec_test PRIVATE GRANQ_SPEC_DIR="${PROJECT_SOURCE_DIR}/deploy/specs"
                          GRANQ_PROTO_DIR="${PROJECT_SOURCE_DIR}/proto/granq/v1")
gtest_discover_tests(spec_test)

# Studies: expansion of a StudySpec into points and its validation.
add_executable(study_test study_test.cc)
target_link_libraries(study_test PRIVATE granq_spec GTest::gtest_main granq_warnings)
gtest_discover_tests(study_test)

# Resources: their validation, the estimates of spec/resources.h and FillResources.
add_executable(resources_test resources_test.cc)
target_link_libraries(resources_test PRIVATE granq_spec GTest::gtest_main granq_warnings)
gtest_discover_tests(resources_test)
