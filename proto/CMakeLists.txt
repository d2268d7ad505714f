# granq_proto: C++ messages and gRPC stubs generated from the versioned contract granq/v1/.
add_library(granq_proto STATIC
  granq/v1/journal.proto
  granq/v1/run_spec.proto
  granq/v1/simulation_service.proto
  granq/v1/study.proto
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

# granq_wire: what every program talking to granqd shares besides the stubs: run specs as JSON
# (protobuf's JSON mapping), the records of granq_formats to and from their messages, and the run
# journal a Slurm job writes and granqd follows (SHA-256 of its files by OpenSSL). No engine: the
# journal's writer implements granq::RunSink, an interface of inline functions only.
find_package(OpenSSL REQUIRED)
add_library(granq_wire STATIC
  wire/journal.cc
  wire/records.cc
  wire/spec_json.cc
)
target_include_directories(granq_wire PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(granq_wire PUBLIC granq_proto granq_formats
                      PRIVATE OpenSSL::Crypto granq_warnings)

# granq_report: a study's results from its runs (StudyPointResults, for granqd and granq-sim
# alike), its report (CSV, SVG figures, HTML) and the gnuplot runner the figures and `granq plot`
# share. Beside granq_wire because it is built on the messages; no engine, so that the client
# links it.
add_library(granq_report STATIC report/gnuplot.cc report/study_report.cc
            report/study_results.cc)
target_include_directories(granq_report PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(granq_report PUBLIC granq_analysis granq_wire granq_proto
                      PRIVATE granq_warnings)
