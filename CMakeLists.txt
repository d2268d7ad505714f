cmake_minimum_required(VERSION 3.25)
project(granq VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(GRANQ_BUILD_TESTS "Build the GoogleTest suite" ON)
option(GRANQ_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
option(GRANQ_FUZZ "Build the libFuzzer targets (clang only)" OFF)
option(GRANQ_NATIVE "Compile the engine for this machine's CPU (-march=native)" OFF)

# All programs land in build/bin (granq-sim, later granqd and granq).
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

# Warnings for our own targets only (generated protobuf code gets none added).
add_library(granq_warnings INTERFACE)
target_compile_options(granq_warnings INTERFACE -Wall -Wextra)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)

include(GNUInstallDirs)

add_subdirectory(src)
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(client)

# `cmake --install build` (prefix /usr/local by default): the three programs, the systemd unit
# where systemd looks for local units (its ExecStart is PREFIX/bin/granqd), and the example
# configuration, tokens file and specs beside the documentation.
install(FILES deploy/systemd/granqd.service DESTINATION lib/systemd/system)
install(FILES deploy/systemd/granqd.conf.example deploy/systemd/tokens.example
        DESTINATION ${CMAKE_INSTALL_DOCDIR}/examples)
install(DIRECTORY deploy/specs/ DESTINATION ${CMAKE_INSTALL_DOCDIR}/examples/specs)
install(FILES README.md LICENSE CITATION.cff docs/physics.md docs/interfaces.md docs/service.md
        DESTINATION ${CMAKE_INSTALL_DOCDIR})

if(GRANQ_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  add_subdirectory(tests)
endif()
