# Tests. Every *_test.cpp under tests/core and tests/server is compiled into one Catch2
# executable per folder and registered with CTest once per file (Catch2's
# --filenames-as-tags), so `ctest` lists one entry per module. Labels:
#   unit        core and server unit tests (also run under ASan+UBSan)
#   integration a real smiled process driven over HTTP (scripts under tests/integration)
#   browser     headless chromium through playwright-core
#   format      clang-format check
#   fuzz        bounded libFuzzer runs
add_library(smiled_catch_main OBJECT catch_main.cpp)
target_link_libraries(smiled_catch_main PUBLIC Catch2::Catch2)
# Only Catch2's own code is in this object: it is not held to our warning flags (g++ 12
# reports a false -Wmaybe-uninitialized in Catch2's std::regex use under ASan).
smiled_target_sanitize(smiled_catch_main)

set(SMILED_TEST_ENV "SMILED_RIGS_DIR=${SMILED_RIGS_DIR}"
                    "SMILED_SOURCE_DIR=${CMAKE_SOURCE_DIR}")

# smiled_add_catch_tests(<exe> <folder> <label> <libs...>)
function(smiled_add_catch_tests exe folder label)
  file(GLOB test_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*_test.cpp")
  if(NOT test_sources)
    return()
  endif()
  add_executable(${exe} ${test_sources} $<TARGET_OBJECTS:smiled_catch_main>)
  target_link_libraries(${exe} PRIVATE Catch2::Catch2 ${ARGN})
  target_compile_definitions(${exe} PRIVATE
    SMILED_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
  smiled_target_defaults(${exe})
  foreach(src IN LISTS test_sources)
    get_filename_component(stem "${src}" NAME_WE)
    string(REGEX REPLACE "_test$" "" module "${stem}")
    # Tests that need ../shared/rigs say SKIPPED (exit 77) when it is absent.
    if(module MATCHES "facecap")
      add_test(NAME ${folder}.${module}
               COMMAND sh "${CMAKE_CURRENT_SOURCE_DIR}/run-needing-rigs.sh"
                       $<TARGET_FILE:${exe}> "-#" "[#${stem}]")
      set_tests_properties(${folder}.${module} PROPERTIES SKIP_RETURN_CODE 77)
    else()
      add_test(NAME ${folder}.${module} COMMAND ${exe} "-#" "[#${stem}]")
    endif()
    set_tests_properties(${folder}.${module} PROPERTIES LABELS "${label}"
                         ENVIRONMENT "${SMILED_TEST_ENV}")
  endforeach()
endfunction()

smiled_add_catch_tests(core_tests core unit smiled_core Boost::headers nanoflann::nanoflann
                       nlohmann_json::nlohmann_json)
if(SMILED_BUILD_SERVER)
  smiled_add_catch_tests(server_tests server unit smiled_server_lib PkgConfig::HTTPLIB)
  if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/integration/CMakeLists.txt")
    add_subdirectory(integration)
  endif()
  if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/browser/CMakeLists.txt")
    add_subdirectory(browser)
  endif()
endif()
if(SMILED_BUILD_BENCH AND NOT SMILED_SANITIZE)
  add_subdirectory(bench)
endif()
if(SMILED_BUILD_FUZZ AND EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/fuzz/CMakeLists.txt")
  add_subdirectory(fuzz)
endif()
# The normal build runs the fuzz targets too (fuzz.run: a separate clang build tree).
if(SMILED_BUILD_SERVER AND NOT SMILED_SANITIZE AND NOT SMILED_BUILD_FUZZ
   AND EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/fuzz/register.cmake")
  include("${CMAKE_CURRENT_SOURCE_DIR}/fuzz/register.cmake")
endif()


# The format check: every C++ file of ours must be clang-formatted.
find_program(CLANG_FORMAT clang-format)
if(CLANG_FORMAT AND NOT SMILED_SANITIZE)
  add_test(NAME format.check
           COMMAND sh "${CMAKE_SOURCE_DIR}/scripts/check-format.sh" "${CLANG_FORMAT}"
           WORKING_DIRECTORY "${CMAKE_SOURCE_DIR}")
  set_tests_properties(format.check PROPERTIES LABELS format)
endif()

# openapi.redocly: proto/openapi.json lints clean (no error, no warning) under the pinned
# Redocly CLI (tests/openapi/redocly/package-lock.json), with the root redocly.yaml (the
# config a plain `redocly lint proto/openapi.json` from the repository root finds).
# The fixture installs it with `npm ci` into the build dir in the test stage, never at build
# time; it reaches only the npm registry, and nothing when the install is current.
find_program(SMILED_NODE_LINT node)
find_program(SMILED_NPM_LINT npm)
if(SMILED_NODE_LINT AND SMILED_NPM_LINT AND NOT SMILED_SANITIZE)
  set(_redocly_src "${CMAKE_CURRENT_SOURCE_DIR}/openapi/redocly")
  set(_redocly_npm "${CMAKE_CURRENT_BINARY_DIR}/redocly-npm")
  add_test(NAME openapi.redocly.setup
           COMMAND "${SMILED_NODE_LINT}" "${_redocly_src}/setup.mjs" "${_redocly_npm}")
  set_tests_properties(openapi.redocly.setup PROPERTIES LABELS format TIMEOUT 300
                       FIXTURES_SETUP smiled_redocly_npm)
  add_test(NAME openapi.redocly
           COMMAND "${SMILED_NODE_LINT}" "${_redocly_src}/lint.mjs" "${_redocly_npm}/node_modules"
                   "${CMAKE_SOURCE_DIR}/redocly.yaml"
                   "${CMAKE_SOURCE_DIR}/proto/openapi.json")
  set_tests_properties(openapi.redocly PROPERTIES LABELS format TIMEOUT 120
                       FIXTURES_REQUIRED smiled_redocly_npm)
endif()

# build.require_player: with SMILED_REQUIRE_PLAYER=ON (what scripts/dev.sh and the Dockerfile
# build), a missing three.js is a configure error, not a player page without it. Configures
# a throwaway tree (only the server, no tests) with SMILED_THREE_DIR pointing nowhere.
if(NOT SMILED_SANITIZE)
  add_test(NAME build.require_player
           COMMAND sh "${CMAKE_CURRENT_SOURCE_DIR}/build/require_player.sh" "${CMAKE_COMMAND}"
                   "${CMAKE_SOURCE_DIR}" "${CMAKE_CURRENT_BINARY_DIR}/require-player")
  set_tests_properties(build.require_player PROPERTIES LABELS format TIMEOUT 120)
endif()

# Build-free checks of docker/ (no Docker engine on the build machines).
find_program(SMILED_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(SMILED_PYTHON3)
  add_test(NAME docker.lint COMMAND ${SMILED_PYTHON3} "${CMAKE_CURRENT_SOURCE_DIR}/docker/lint.py")
  set_tests_properties(docker.lint PROPERTIES LABELS format)
endif()
# Offline schema check of the Kubernetes manifests in docker/k8s (tests/k8s).
add_subdirectory(k8s)
