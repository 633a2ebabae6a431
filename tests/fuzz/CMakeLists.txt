# libFuzzer targets (issue 8): every parser that takes outside bytes. Built only with
# SMILED_BUILD_FUZZ=ON and clang (Debian `clang` + `libclang-rt-14-dev`); the normal test
# command builds them in a separate clang build tree through register.cmake/run-fuzz.sh.
#   fuzz_api_ingest  POST /v1/responses, PUT /v1/faces/{id} (handlers, real store)
#   fuzz_api_rigs    POST /v1/solve, POST /v1/rigs json + glb (handlers, real store)
#   fuzz_compact_rig smiled::ParseCompactRig (+ write/reparse round trip)
#   fuzz_glb         smiled::LoadGltfRig, smiled::ReadGltfPrimitive
#   fuzz_train       server TrainModel and core PVL on arbitrary faces and ratings
# Seeds: corpus/<target without fuzz_>/ (regenerate with make_seeds.py). CTest: fuzz.<target>
# runs SMILED_FUZZ_SECONDS over a scratch copy of the corpus; any crash fails it and leaves
# the input under ${CMAKE_BINARY_DIR}/fuzz-artifacts/.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(WARNING "SMILED_BUILD_FUZZ needs clang (-DCMAKE_CXX_COMPILER=clang++): "
                  "the fuzz targets are not built")
  return()
endif()

set(SMILED_FUZZ_SECONDS 20 CACHE STRING "Seconds each fuzz.<target> test fuzzes")
set(SMILED_FUZZ_RSS_MB 2048 CACHE STRING "libFuzzer -rss_limit_mb")
set(instrument -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
               -fno-omit-frame-pointer)

# Coverage feedback and sanitizers in the code under test, not only in the harnesses.
foreach(lib smiled_core smiled_server_lib)
  if(TARGET ${lib})
    target_compile_options(${lib} PRIVATE ${instrument})
    target_link_options(${lib} INTERFACE -fsanitize=address,undefined)
  endif()
endforeach()

set(fuzz_targets)
function(smiled_add_fuzzer name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARGN})
  smiled_target_defaults(${name})
  target_compile_options(${name} PRIVATE ${instrument})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  string(REGEX REPLACE "^fuzz_" "" corpus "${name}")
  set(scratch "${CMAKE_BINARY_DIR}/fuzz-work/${corpus}")
  set(artifacts "${CMAKE_BINARY_DIR}/fuzz-artifacts")
  # The committed corpus is read only; new inputs go to the scratch directory (first).
  add_test(NAME fuzz.${corpus}
           COMMAND sh -c "mkdir -p \"$1\" \"$2\" && exec \"$3\" -max_total_time=$4 \
-rss_limit_mb=$5 -timeout=60 -print_final_stats=1 -artifact_prefix=\"$2/$6-\" \"$1\" \"$7\""
                   sh "${scratch}" "${artifacts}" $<TARGET_FILE:${name}> ${SMILED_FUZZ_SECONDS}
                   ${SMILED_FUZZ_RSS_MB} ${corpus} "${CMAKE_CURRENT_SOURCE_DIR}/corpus/${corpus}")
  set_tests_properties(fuzz.${corpus} PROPERTIES LABELS fuzz
                       TIMEOUT 600
                       ENVIRONMENT "ASAN_OPTIONS=detect_leaks=1:abort_on_error=1;UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
  set(fuzz_targets ${fuzz_targets} ${name} PARENT_SCOPE)
endfunction()

smiled_add_fuzzer(fuzz_compact_rig smiled_core)
smiled_add_fuzzer(fuzz_glb smiled_core)
if(TARGET smiled_server_lib)
  smiled_add_fuzzer(fuzz_api_ingest smiled_server_lib)
  smiled_add_fuzzer(fuzz_api_rigs smiled_server_lib)
  smiled_add_fuzzer(fuzz_train smiled_server_lib)
  foreach(t fuzz_api_ingest fuzz_api_rigs)
    target_include_directories(${t} PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}")
  endforeach()
endif()
add_custom_target(smiled_fuzz DEPENDS ${fuzz_targets})
