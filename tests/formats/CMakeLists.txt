# The file formats on their own (granq_formats links no engine), and the extended XYZ read back by
# the field's own reader, ASE (Debian python3-ase, run by Debian's /usr/bin/python3).
add_executable(formats_test formats_test.cc)
target_link_libraries(formats_test PRIVATE granq_formats granq_warnings GTest::gtest_main)
gtest_discover_tests(formats_test)

find_program(DEBIAN_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
add_test(NAME AseReadsSnapshots
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/ase_read_back.sh $<TARGET_FILE:granq-sim>
          ${DEBIAN_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/ase_read_back.py)
set_tests_properties(AseReadsSnapshots PROPERTIES TIMEOUT 300)

# The run journal of granq-sim --worker (proto/wire/journal.h): framing, torn tails, damage.
add_executable(journal_test journal_test.cc)
target_link_libraries(journal_test PRIVATE granq_wire granq_warnings GTest::gtest_main)
gtest_discover_tests(journal_test)
