# Integration scripts: each tests/integration/*.sh (except lib.sh) starts its own real
# smiled on a free loopback port and drives it with curl. Every response they fetch is
# captured under ${SMILED_CAPTURE_DIR} and then validated against proto/openapi.json.
set(SMILED_CAPTURE_DIR "${CMAKE_BINARY_DIR}/integration-captures")
find_program(SMILED_PYTHON3_IT python3 PATHS /usr/bin NO_DEFAULT_PATH)

add_test(NAME integration.setup
         COMMAND ${CMAKE_COMMAND} -E rm -rf "${SMILED_CAPTURE_DIR}")
set_tests_properties(integration.setup PROPERTIES FIXTURES_SETUP smiled_captures
                     LABELS integration)

file(GLOB scripts CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.sh")
list(REMOVE_ITEM scripts "${CMAKE_CURRENT_SOURCE_DIR}/lib.sh")
set(integration_tests)
foreach(script IN LISTS scripts)
  get_filename_component(name "${script}" NAME_WE)
  add_test(NAME integration.${name} COMMAND bash "${script}")
  set_tests_properties(integration.${name} PROPERTIES
    LABELS integration
    FIXTURES_REQUIRED smiled_captures
    TIMEOUT 600
    ENVIRONMENT "SMILED_BIN=$<TARGET_FILE:smiled>;SMILED_CAPTURE=${SMILED_CAPTURE_DIR};SMILED_RIGS_DIR=${SMILED_RIGS_DIR};SMILED_SOURCE_DIR=${CMAKE_SOURCE_DIR}")
  list(APPEND integration_tests integration.${name})
endforeach()
# nginx.sh: a real nginx in front of a primary and two replicas (about 40 s; its kill -9
# figures and the two-poll propagation are timed, so alone). crash_soak.sh: 100 kill -9s
# of the primary under ingest (about 3 minutes; CRASH_SOAK_KILLS for more).
if(TEST integration.nginx)
  set_tests_properties(integration.nginx PROPERTIES TIMEOUT 120 RUN_SERIAL TRUE)
endif()
if(TEST integration.crash_soak)
  set_tests_properties(integration.crash_soak PROPERTIES TIMEOUT 360)
endif()

if(SMILED_PYTHON3_IT)
  set(checker "${CMAKE_SOURCE_DIR}/tests/openapi/check_openapi.py")
  set(doc "${CMAKE_SOURCE_DIR}/proto/openapi.json")
  add_test(NAME openapi.selftest COMMAND ${SMILED_PYTHON3_IT} "${checker}" selftest "${doc}")
  add_test(NAME openapi.structure COMMAND ${SMILED_PYTHON3_IT} "${checker}" structure "${doc}")
  add_test(NAME openapi.routes
           COMMAND sh -c "\"$1\" routes | \"$2\" \"$3\" routes \"$4\" -" sh
                   $<TARGET_FILE:smiled> ${SMILED_PYTHON3_IT} "${checker}" "${doc}")
  # Every response the integration scripts captured must match its schema.
  add_test(NAME openapi.responses
           COMMAND ${SMILED_PYTHON3_IT} "${checker}" validate "${doc}" "${SMILED_CAPTURE_DIR}")
  set_tests_properties(openapi.selftest openapi.structure openapi.routes openapi.responses
                       PROPERTIES LABELS integration)
  set_tests_properties(openapi.responses PROPERTIES DEPENDS "${integration_tests}"
                       FIXTURES_REQUIRED smiled_captures)
endif()
