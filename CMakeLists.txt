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
# where systemd looks for units (its ExecStart rewritten to PREFIX/bin/granqd at install time),
# man pages, bash completion, and the example configuration, tokens file and specs beside the
# documentation.
install(CODE "
  file(READ \"${PROJECT_SOURCE_DIR}/deploy/systemd/granqd.service\" unit)
  string(REPLACE \"/usr/local/bin/granqd\" \"\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_BINDIR}/granqd\"
         unit \"\${unit}\")
  set(target \"\$ENV{DESTDIR}\${CMAKE_INSTALL_PREFIX}/lib/systemd/system/granqd.service\")
  message(STATUS \"Installing: \${target}\")
  file(WRITE \"\${target}\" \"\${unit}\")
")
install(FILES deploy/systemd/granqd.conf.example deploy/systemd/tokens.example
        DESTINATION ${CMAKE_INSTALL_DOCDIR}/examples)
install(DIRECTORY deploy/specs/ DESTINATION ${CMAKE_INSTALL_DOCDIR}/examples/specs)
install(FILES README.md LICENSE CITATION.cff docs/physics.md docs/interfaces.md docs/service.md
              docs/studies.md
        DESTINATION ${CMAKE_INSTALL_DOCDIR})

# Man pages from the programs' own --help and --version (help2man), and granq's bash completion
# from its parser (`granq completion`).
find_program(HELP2MAN help2man REQUIRED)
set(GRANQ_MAN_PAGES)
foreach(page IN ITEMS "granq|1|the command-line client of granqd|--help-all"
                      "granqd|8|the granq simulation daemon|--help"
                      "granq-sim|1|run one granq simulation without the daemon|--help")
  string(REPLACE "|" ";" page "${page}")
  list(GET page 0 program)
  list(GET page 1 section)
  list(GET page 2 name)
  list(GET page 3 help_option)
  set(man ${PROJECT_BINARY_DIR}/man/${program}.${section})
  add_custom_command(
    OUTPUT ${man}.gz
    COMMAND ${CMAKE_COMMAND} -E make_directory ${PROJECT_BINARY_DIR}/man
    COMMAND ${HELP2MAN} --no-info --no-discard-stderr --section=${section} --name=${name}
            --help-option=${help_option} --version-option=--version --output=${man}
            $<TARGET_FILE:${program}>
    COMMAND gzip -9nf ${man}
    DEPENDS ${program}
    COMMENT "Man page ${program}(${section})"
    VERBATIM)
  list(APPEND GRANQ_MAN_PAGES ${man}.gz)
  install(FILES ${man}.gz DESTINATION ${CMAKE_INSTALL_MANDIR}/man${section})
endforeach()
set(GRANQ_COMPLETION ${PROJECT_BINARY_DIR}/completion/granq)
add_custom_command(
  OUTPUT ${GRANQ_COMPLETION}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${PROJECT_BINARY_DIR}/completion
  COMMAND sh -c "$<TARGET_FILE:granq> completion > ${GRANQ_COMPLETION}"
  DEPENDS granq
  COMMENT "bash completion for granq"
  VERBATIM)
add_custom_target(granq_docs ALL DEPENDS ${GRANQ_MAN_PAGES} ${GRANQ_COMPLETION})
install(FILES ${GRANQ_COMPLETION} DESTINATION ${CMAKE_INSTALL_DATADIR}/bash-completion/completions)

# `cpack -G DEB` in the build directory: granq_VERSION_ARCH.deb for /usr, its dependencies
# found by dpkg-shlibdeps, a granq system user and /etc/granq made by its postinst
# (deploy/debian/), and the service enabled and started where systemd runs.
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME granq)
set(CPACK_PACKAGE_VENDOR "granq developers")
set(CPACK_PACKAGE_CONTACT "granq developers <granq@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY
    "simulation service for electrically charged granular gases")
set(CPACK_DEBIAN_PACKAGE_DESCRIPTION
    "simulation service for electrically charged granular gases\n\
 granq simulates inelastic hard spheres carrying point charges in a periodic cube: velocity\n\
 Verlet for the Coulomb forces (minimum image, Ewald or PPPM) and hard-sphere collisions with\n\
 normal and tangential restitution. granqd serves runs over gRPC with a job store in SQLite,\n\
 live telemetry and a dashboard; granq is its client; granq-sim runs one spec on its own.")
set(CPACK_STRIP_FILES ON)
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "adduser")
# The Python client (lib/python3/dist-packages/granq) needs these; the programs do not.
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS
    "gnuplot-nox, python3-grpcio, python3-protobuf, python3-numpy, python3-pandas")
set(CPACK_DEBIAN_PACKAGE_SUGGESTS "python3-ase, sqlite3")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
    ${PROJECT_SOURCE_DIR}/deploy/debian/postinst ${PROJECT_SOURCE_DIR}/deploy/debian/prerm
    ${PROJECT_SOURCE_DIR}/deploy/debian/postrm)
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION ON)
include(CPack)

if(GRANQ_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  add_subdirectory(tests)
endif()
