# The Python client (package granq, docs/python.md): its modules from client/python/granq/ and
# the message and stub modules generated from proto/granq/v1/ by Debian's protoc and
# grpc_python_plugin (python3-grpc-tools' bundled protoc is too old for `optional` fields), all
# under build/python/, importable with PYTHONPATH=build/python and installed by cmake --install.
find_program(GRANQ_GRPC_PYTHON_PLUGIN grpc_python_plugin REQUIRED)
set(GRANQ_PYTHON_DIR ${PROJECT_BINARY_DIR}/python)
set(proto_dir ${PROJECT_SOURCE_DIR}/proto)
set(protos run_spec simulation_service study)
set(generated)
foreach(name ${protos})
  list(APPEND generated ${GRANQ_PYTHON_DIR}/granq/v1/${name}_pb2.py
       ${GRANQ_PYTHON_DIR}/granq/v1/${name}_pb2_grpc.py)
endforeach()
set(proto_files)
foreach(name ${protos})
  list(APPEND proto_files ${proto_dir}/granq/v1/${name}.proto)
endforeach()
add_custom_command(
  OUTPUT ${generated}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${GRANQ_PYTHON_DIR}/granq/v1
  COMMAND protobuf::protoc -I ${proto_dir} --python_out=${GRANQ_PYTHON_DIR}
          --grpc_out=${GRANQ_PYTHON_DIR}
          --plugin=protoc-gen-grpc=${GRANQ_GRPC_PYTHON_PLUGIN} ${proto_files}
  DEPENDS ${proto_files}
  COMMENT "Python messages and stubs of granq.v1")
set(sources __init__.py client.py errors.py)
set(copied)
foreach(file ${sources})
  add_custom_command(
    OUTPUT ${GRANQ_PYTHON_DIR}/granq/${file}
    COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/granq/${file}
            ${GRANQ_PYTHON_DIR}/granq/${file}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/granq/${file})
  list(APPEND copied ${GRANQ_PYTHON_DIR}/granq/${file})
endforeach()
add_custom_command(
  OUTPUT ${GRANQ_PYTHON_DIR}/granq/v1/__init__.py
  COMMAND ${CMAKE_COMMAND} -E touch ${GRANQ_PYTHON_DIR}/granq/v1/__init__.py
  DEPENDS ${generated})
add_custom_command(
  OUTPUT ${GRANQ_PYTHON_DIR}/pyproject.toml
  COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/pyproject.toml
          ${GRANQ_PYTHON_DIR}/pyproject.toml
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/pyproject.toml)
add_custom_target(granq_python ALL
  DEPENDS ${generated} ${copied} ${GRANQ_PYTHON_DIR}/granq/v1/__init__.py
          ${GRANQ_PYTHON_DIR}/pyproject.toml)
# Debian's python3 looks in /usr/lib/python3/dist-packages; under /usr/local that is
# lib/python3/dist-packages too.
install(DIRECTORY ${GRANQ_PYTHON_DIR}/granq DESTINATION lib/python3/dist-packages
        FILES_MATCHING PATTERN "*.py")
