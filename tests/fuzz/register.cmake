# tests/fuzz/register.cmake — included from tests/CMakeLists.txt of the normal build:
# registers `fuzz.run`, which configures and builds a separate clang build tree
# (${CMAKE_BINARY_DIR}/fuzz-build, SMILED_BUILD_FUZZ=ON, only the fuzz targets built) and
# runs every fuzz target for SMILED_FUZZ_SECONDS over its committed corpus (run-fuzz.sh).
# SKIPPED (exit 77) when clang++ cannot link -fsanitize=fuzzer.
if(NOT SMILED_BUILD_FUZZ)
  find_program(SMILED_FUZZ_CLANGXX NAMES clang++ clang++-14)
  set(SMILED_FUZZ_RUN_SECONDS 20 CACHE STRING "Seconds each fuzz target runs in fuzz.run")
  if(SMILED_FUZZ_CLANGXX)
    add_test(NAME fuzz.run
             COMMAND sh "${CMAKE_CURRENT_LIST_DIR}/run-fuzz.sh" "${CMAKE_SOURCE_DIR}"
                     "${CMAKE_BINARY_DIR}/fuzz-build" "${SMILED_FUZZ_CLANGXX}"
                     "${SMILED_FUZZ_RUN_SECONDS}")
    # It builds with SMILED_FUZZ_JOBS (default 2) compilers, so it claims two ctest slots.
    set_tests_properties(fuzz.run PROPERTIES LABELS fuzz TIMEOUT 3600 SKIP_RETURN_CODE 77
                         PROCESSORS 2 ENVIRONMENT "SMILED_RIGS_DIR=${SMILED_RIGS_DIR}")
  endif()
endif()
