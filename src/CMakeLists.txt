# granq_engine: the physics. Depends on Eigen, OpenMP and FFTW only; nothing here includes gRPC,
# protobuf or SQLite (tests/engine/no_service_deps_test checks the sources).
add_library(granq_engine STATIC
  granq/cell_grid.cc
  granq/checkpoint.cc
  granq/collision/collision_operator.cc
  granq/collision/contact_detector.cc
  granq/coulomb/column_fft.cc
  granq/coulomb/coulomb_solver.cc
  granq/coulomb/ewald_coulomb.cc
  granq/coulomb/ewald_real_space.cc
  granq/coulomb/fftw_plan.cc
  granq/coulomb/minimum_image_coulomb.cc
  granq/coulomb/pppm_coulomb.cc
  granq/field_error.cc
  granq/initial_state.cc
  granq/io/output_directory.cc
  granq/observe/radial_distribution.cc
  granq/observe/snapshot.cc
  granq/observe/telemetry.cc
  granq/random.cc
  granq/run_driver.cc
  granq/simulation.cc
)
target_include_directories(granq_engine PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# FFTW 3 for PPPM: Debian 12 ships no CMake config for it, only pkg-config.
find_package(PkgConfig REQUIRED)
pkg_check_modules(FFTW3 REQUIRED IMPORTED_TARGET fftw3)
target_link_libraries(granq_engine PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX PkgConfig::FFTW3
                      PRIVATE granq_warnings)
# sqrt without errno lets the pair loops vectorise; no engine code reads errno after math.
# No contraction into FMA: results must not depend on which instruction set a clone uses.
target_compile_options(granq_engine PRIVATE -fno-math-errno -ffp-contract=off)
if(GRANQ_NATIVE)
  target_compile_options(granq_engine PRIVATE -march=native)
endif()
