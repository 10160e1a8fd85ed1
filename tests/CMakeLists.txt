add_library(stalk_test_main OBJECT test_main.cpp)
target_link_libraries(stalk_test_main PUBLIC Catch2::Catch2)
# Test environment: one OpenMP thread (ctest -j2 runs two tests at once on the 2-core machine; tests
# that compare thread counts call omp_set_num_threads themselves). In the sanitizer build
# (STALK_SANITIZE) also: UBSan findings print a stack and stop the process (the compile option
# -fno-sanitize-recover=all already makes them fatal; halt_on_error=1 says so again at run time), ASan
# keeps leak detection on (Linux default, named here), and the tests get a longer time limit
# (ASan + UBSan run the engine about 2-4x slower).
set(STALK_TEST_ENV "OMP_NUM_THREADS=1")
set(STALK_TEST_TIMEOUT 1500)
if(STALK_SANITIZE)
  set(STALK_ASAN_OPTIONS "detect_leaks=1:check_initialization_order=1:strict_init_order=1")
  list(APPEND STALK_TEST_ENV "ASAN_OPTIONS=${STALK_ASAN_OPTIONS}" "UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
  set(STALK_TEST_TIMEOUT 3600)
endif()
# One executable per concept file: test_<concept>.cpp -> ctest name <concept>
file(GLOB TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
list(REMOVE_ITEM TEST_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_main.cpp)
foreach(src ${TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE stalk_test_main stalk_config stalk_uq stalk_calib stalk_core Catch2::Catch2)
  target_compile_definitions(${name} PRIVATE STALK_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
  if(name STREQUAL "test_diagnose_lab")
    continue()  # registered in two halves below
  endif()
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES ENVIRONMENT "${STALK_TEST_ENV}" TIMEOUT ${STALK_TEST_TIMEOUT})
endforeach()

# test_diagnose_lab holds eleven end-to-end diagnoses (about 12.5 min on one core in all, more than every other
# test together): two ctest entries of five and six cases (Catch test specs; a comma is OR) so that `ctest -j2` runs
# them side by side instead of leaving one core idle behind it.
# (session 17: 256 s and 563 s with the bond damping case in the second; 461 s and 244 s with it in the
# first; the threads case then moved to the second. Session 18: 535 s and 295 s; the first half's cases
# alone, one core: bond damping 192 s, seating + compliance 130 s, softening 81 s, null 39 s, so softening
# moved to the second half. Session 22 added pith (56 s) and gravity (26 s) to the first, tool friction (32 s)
# to the second)
set(STALK_LAB_HALF_A
  "null data*,seating and compliance hidden*,hidden viscous bond damping*,a hidden pith core*,hidden gravity*")
set(STALK_LAB_HALF_B
  "hidden bond softening is found*,hidden machine compliance*,a hidden seating offset*,two hidden effects*,hidden tool friction*,the diagnosis is the same with 1 and 2 threads")
add_test(NAME test_diagnose_lab_a COMMAND test_diagnose_lab "${STALK_LAB_HALF_A}")
add_test(NAME test_diagnose_lab_b COMMAND test_diagnose_lab "${STALK_LAB_HALF_B}")
# the two patterns together list every case exactly once (a renamed case cannot drop out unseen)
add_test(NAME lab_halves COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/lab_halves.sh $<TARGET_FILE:test_diagnose_lab>
  "${STALK_LAB_HALF_A}" "${STALK_LAB_HALF_B}")
# Under the sanitizers each half takes 90-105 min on one core (session 12: 5501 s and 6259 s),
# more than the other tests' limit: 4 h.
set(STALK_LAB_TIMEOUT ${STALK_TEST_TIMEOUT})
if(STALK_SANITIZE)
  set(STALK_LAB_TIMEOUT 14400)
endif()
# COST: a clean clone has no timing data from an earlier run, and CTest would start the halves last,
# after the short tests, leaving a core idle at the end; the largest cost first keeps both cores busy.
set_tests_properties(test_diagnose_lab_a test_diagnose_lab_b PROPERTIES
  ENVIRONMENT "${STALK_TEST_ENV}" TIMEOUT ${STALK_LAB_TIMEOUT} COST 400)

# Command-line tests (shell scripts driving the stalk program)
add_test(NAME cli_calibrate COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_calibrate.sh $<TARGET_FILE:stalk> ${PROJECT_SOURCE_DIR})
set_tests_properties(cli_calibrate PROPERTIES ENVIRONMENT "${STALK_TEST_ENV}" TIMEOUT ${STALK_TEST_TIMEOUT} COST 30)
add_test(NAME cli_simulate COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_simulate.sh $<TARGET_FILE:stalk>)
set_tests_properties(cli_simulate PROPERTIES ENVIRONMENT "${STALK_TEST_ENV}" TIMEOUT ${STALK_TEST_TIMEOUT} COST 20)
# the next longest (about 66 s and 35 s) before the short ones, so the short ones fill the end
set_tests_properties(test_calibration PROPERTIES COST 60)

# The MPI ensemble test drives a small executable under mpirun.
if(TARGET test_mpi_ensemble AND TARGET stalk_mpi_ensemble_check)
  add_dependencies(test_mpi_ensemble stalk_mpi_ensemble_check)
  target_compile_definitions(test_mpi_ensemble PRIVATE STALK_MPI_CHECK_EXE="$<TARGET_FILE:stalk_mpi_ensemble_check>")
  if(STALK_SANITIZE)
    # Open MPI leaks by design (MPI_Init/MPI_Finalize allocations never freed, many of them in MCA
    # components that are dlclose'd before LeakSanitizer runs, so their stacks read "<unknown module>"
    # and a suppression file cannot match them): the MPI ranks would fail at exit. Leak detection is
    # therefore off for this one test only; the code it drives (run_ensemble, the HDF5 store) is
    # leak-checked by test_ensemble and test_h5_store. Every other ASan/UBSan check stays on.
    set_tests_properties(test_mpi_ensemble PROPERTIES PROCESSORS 2 TIMEOUT ${STALK_TEST_TIMEOUT}
      ENVIRONMENT "OMP_NUM_THREADS=1;ASAN_OPTIONS=detect_leaks=0:check_initialization_order=1:strict_init_order=1;UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
  else()
    set_tests_properties(test_mpi_ensemble PROPERTIES PROCESSORS 2 TIMEOUT 300)
  endif()
endif()
# a build without MPI: the test exits with 77 and CTest shows it as skipped, not passed
set_tests_properties(test_mpi_ensemble PROPERTIES SKIP_RETURN_CODE 77)
