# Browser tests (label `browser`): headless Debian chromium driven by playwright-core from
# npm (package-lock.json committed; never a downloaded browser) against a real
# `smiled serve --demo` on a free port with a temporary database. Screenshots and server
# logs go to ${CMAKE_CURRENT_BINARY_DIR}/artifacts.
#
#   browser.setup      fixture: `npm ci` into the build dir (skipped when already current)
#   browser.pages      the web routes over HTTP (content types, ETags, render.svg errors)
#   browser.survey     a rating end to end; a rating made offline delivered later
#   browser.dashboard  bins, tables, curves, samples and gallery of the demo model
#   browser.survey_layout   phone and tablet layouts: one screen, the next face in view
#   browser.survey_offline  survey/next?count=, 10 ratings offline with a reload, delivered
#   browser.survey_ids      participant ids: URL errors, the server's rule, own messages
#   browser.survey_empty    an empty server says there is nothing to rate yet
#   browser.survey_a11y     radio groups, focus, axe-core scans, the page's screenshots
#   browser.survey_token    with tokens: the page sends its ingest token on survey/next and
#                           posts a rating; without one it says it is not authorised
#   browser.rig_render facecap.glb in three.js (WebGL on SwiftShader): default rig smiles
#                      per level rendered to artifacts/rig_render.png; both corners rise at
#                      High, mouths about as mirror-symmetric as the neutral (issue 20).
#                      Needs the shared rigs (SMILED_RIGS_DIR): SKIPPED (77) without them.
#   browser.dashboard_nomodel  no model: the reason at once, calm polling, no console error
#   browser.dashboard_views    heat map, calibration, floors; chart text, axe-core, screenshots
#   browser.gltf_clip  animations?format=gltf of facecap.glb: glTF-Validator clean, three.js
#                      GLTFLoader + AnimationMixer influences equal the JSON weights (issue 16).
#                      Needs the shared rigs: SKIPPED (77) without them.
#   browser.player     the /player/ page plays facecap's GLB clip, scrubs to the apex (the JSON
#                      weights), screenshot artifacts/player.png. Needs the shared rigs.
find_program(SMILED_NODE node)
find_program(SMILED_NPM npm)
find_program(SMILED_CHROMIUM chromium PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT SMILED_CHROMIUM)
  find_program(SMILED_CHROMIUM chromium)
endif()

set(_browser_tests pages survey dashboard survey_layout survey_offline survey_ids survey_empty
                   survey_a11y survey_token rig_render)
list(APPEND _browser_tests dashboard_nomodel dashboard_views gltf_clip player)
if(NOT SMILED_NODE OR NOT SMILED_NPM OR NOT SMILED_CHROMIUM)
  message(STATUS "browser tests: node, npm or chromium missing (Debian: nodejs npm chromium); "
                 "they are registered but report SKIPPED")
  foreach(t IN LISTS _browser_tests)
    add_test(NAME browser.${t}
             COMMAND sh -c "echo 'SKIPPED: node, npm or chromium is not installed'; exit 77")
    set_tests_properties(browser.${t} PROPERTIES LABELS browser SKIP_RETURN_CODE 77)
  endforeach()
  return()
endif()

set(_npm_dir "${CMAKE_CURRENT_BINARY_DIR}/npm")
set(_artifacts "${CMAKE_CURRENT_BINARY_DIR}/artifacts")

add_test(NAME browser.setup
         COMMAND "${SMILED_NODE}" "${CMAKE_CURRENT_SOURCE_DIR}/setup.mjs" "${_npm_dir}")
set_tests_properties(browser.setup PROPERTIES LABELS browser FIXTURES_SETUP smiled_browser_npm
                     TIMEOUT 300)

foreach(t IN LISTS _browser_tests)
  set(_run "")
  set(_timeout 420)
  if(t MATCHES "^(rig_render|gltf_clip|player)$")
    # SKIPPED (exit 77) with a visible line when the shared rigs are absent.
    set(_run sh "${PROJECT_SOURCE_DIR}/tests/run-needing-rigs.sh")
    set(_timeout 180)
  endif()
  add_test(NAME browser.${t}
           COMMAND ${_run} "${SMILED_NODE}" --test --test-reporter=spec
                   "${CMAKE_CURRENT_SOURCE_DIR}/${t}.test.mjs"
           WORKING_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}")
  set_tests_properties(browser.${t} PROPERTIES
    LABELS browser
    FIXTURES_REQUIRED smiled_browser_npm
    RUN_SERIAL TRUE
    TIMEOUT ${_timeout}
    ENVIRONMENT "SMILED_BIN=$<TARGET_FILE:smiled>;SMILED_BROWSER_NODE_MODULES=${_npm_dir}/node_modules;SMILED_BROWSER_ARTIFACTS=${_artifacts};SMILED_CHROMIUM=${SMILED_CHROMIUM};SMILED_RIGS_DIR=${SMILED_RIGS_DIR}")
  if(_run)
    set_tests_properties(browser.${t} PROPERTIES SKIP_RETURN_CODE 77)
  endif()
endforeach()
