# granq: the command-line client of granqd.
add_library(granq_client_lib STATIC cli.cc)
target_include_directories(granq_client_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(granq_client_lib PUBLIC granq_proto granq_spec gRPC::grpc++
                      PRIVATE granq_warnings)

add_executable(granq main.cc)
target_link_libraries(granq PRIVATE granq_client_lib granq_warnings)

install(TARGETS granq RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
