# granq_proto: C++ messages and gRPC stubs generated from the versioned contract granq/v1/.
add_library(granq_proto STATIC
  granq/v1/run_spec.proto
  granq/v1/simulation_service.proto
)
target_link_libraries(granq_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
# Generated headers, and wire_limits.h beside the .proto files.
target_include_directories(granq_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR} ${CMAKE_CURRENT_SOURCE_DIR})
protobuf_generate(TARGET granq_proto LANGUAGE cpp
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET granq_proto LANGUAGE grpc
  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
