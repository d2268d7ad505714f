# Google Benchmark programs; not registered with CTest (speed is measured, never asserted).
# lammps_side_by_side.sh (with side_by_side.py) compares granq-sim with LAMMPS on the same
# configurations at the same measured force error, and --scaling times granq-sim for N up to
# 10^6; it drives the built granq-sim, so there is nothing to build here (see README.md,
# "Performance"). contact_time.sh compares the two collisionDetection modes on a dilute charged
# gas (steps, wall time, collision rate, energy).
find_package(benchmark REQUIRED)
add_executable(engine_benchmark engine_benchmark.cc)
target_link_libraries(engine_benchmark PRIVATE granq_engine granq_warnings benchmark::benchmark_main)

add_executable(pppm_benchmark pppm_benchmark.cc)
target_link_libraries(pppm_benchmark PRIVATE granq_engine granq_warnings benchmark::benchmark_main)

# Kernel micro-benchmarks (PPPM phases through a friend accessor, contact detection).
add_executable(kernel_benchmark kernel_benchmark.cc)
target_link_libraries(kernel_benchmark PRIVATE granq_engine granq_warnings benchmark::benchmark_main)

# A bounded load test of a running granqd on loopback (not in CTest).
add_executable(service_load service_load.cc)
target_link_libraries(service_load PRIVATE granq_spec granq_proto gRPC::grpc++ granq_warnings)

# The cost of a large inline initial state to the service, against a generated one, on a
# running granqd (not in CTest).
add_executable(inline_spec_load inline_spec_load.cc)
target_link_libraries(inline_spec_load PRIVATE granq_proto gRPC::grpc++ granq_warnings)
