# One GoogleTest executable per directory, registered with CTest by gtest_discover_tests.
add_subdirectory(engine)
add_subdirectory(spec)
add_subdirectory(sim)
add_subdirectory(formats)
add_subdirectory(analysis)
add_subdirectory(report)
add_subdirectory(client)
add_subdirectory(service)
add_subdirectory(server)
add_subdirectory(fuzz)
add_subdirectory(dashboard)
if(GRANQ_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()

# Comments and documents cite files of this repository (docs/, the seed thesis's equations),
# never documents outside it or issue numbers. (The brackets keep this line from matching.)
add_test(NAME SourcesCiteOnlyTheRepository
  COMMAND sh -c "! grep -rnE --exclude-dir=node_modules 'BRI[E]F|STY[L]E\\.md|TOOL[C]HAIN|SL[U]RM\\.md|\\.\\./sh[a]red|[Ii]ss[u]e [0-9]+' src server client tests proto docs deploy README.md CMakeLists.txt"
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})

# `cmake --install` puts the programs, the systemd unit and the examples where the unit and the
# README say.
add_test(NAME InstallPutsEverythingWhereTheUnitLooks
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install/check_install.sh ${PROJECT_BINARY_DIR})

# The Debian package (cpack -G DEB) installed with apt-get, granqd started as its unit starts it,
# a run submitted with the installed client; purged afterwards. Needs root or passwordless sudo.
add_test(NAME DebianPackageInstallsAndRuns
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install/check_deb.sh ${PROJECT_BINARY_DIR})
set_tests_properties(DebianPackageInstallsAndRuns PROPERTIES RUN_SERIAL TRUE TIMEOUT 600)

# The Python client (client/python/granq) against a real granqd, by Debian's /usr/bin/python3
# and pytest (deploy/setup.sh --test installs python3-grpcio, -protobuf, -pandas, -pytest).
add_test(NAME PythonClient
  COMMAND /usr/bin/python3 -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python)
set_tests_properties(PythonClient PROPERTIES TIMEOUT 300
  ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;GRANQ_BIN=${PROJECT_BINARY_DIR}/bin")

# The example notebook client/python/examples/cooling.ipynb, executed against a real granqd.
add_test(NAME PythonNotebookRuns
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/python/run_notebook.sh ${PROJECT_SOURCE_DIR}
          ${PROJECT_BINARY_DIR})
set_tests_properties(PythonNotebookRuns PROPERTIES TIMEOUT 600)

# The development Slurm cluster of deploy/slurm/dev-cluster.sh comes up, runs batch and array
# jobs with Slurm's states and exit codes, and goes down without leaving a daemon. Needs root.
add_test(NAME SlurmDevClusterRunsJobs
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/slurm/dev_cluster_test.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(SlurmDevClusterRunsJobs PROPERTIES TIMEOUT 300)

# granqd --executor slurm on that cluster, through real processes: a run and a study (a job
# array) with outputs equal to the local executor's, granq cancel, scancel from outside, the
# engine killed (resubmitted from its checkpoint), granqd killed and restarted (reattached, no
# job submitted twice). Needs root.
add_test(NAME SlurmExecutorEndToEnd
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/slurm/slurm_executor_test.sh ${PROJECT_SOURCE_DIR}
          ${PROJECT_BINARY_DIR}/bin)
set_tests_properties(SlurmExecutorEndToEnd PROPERTIES TIMEOUT 900 RUN_SERIAL TRUE)
