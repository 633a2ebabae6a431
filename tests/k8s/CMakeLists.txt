# k8s.validate: the Kubernetes manifests of docker/k8s against the Kubernetes API schemas
# (kubernetes-models, pinned in package-lock.json; unknown fields refused), their
# cross-references, and that nginx-configmap.yaml is docker/nginx.conf rendered now.
# The fixture k8s.setup installs the lock with `npm ci` into the build dir in the test stage
# (never at build time; the npm registry only, nothing when the install is current).
find_program(SMILED_NODE_K8S node)
find_program(SMILED_NPM_K8S npm)
if(NOT SMILED_NODE_K8S OR NOT SMILED_NPM_K8S)
  message(STATUS "k8s.validate: node or npm missing (Debian: nodejs npm); registered as SKIPPED")
  add_test(NAME k8s.validate COMMAND sh -c "echo 'SKIPPED: node or npm is not installed'; exit 77")
  set_tests_properties(k8s.validate PROPERTIES LABELS format SKIP_RETURN_CODE 77)
  return()
endif()
set(_k8s_npm "${CMAKE_CURRENT_BINARY_DIR}/npm")
add_test(NAME k8s.setup COMMAND "${SMILED_NODE_K8S}" "${CMAKE_CURRENT_SOURCE_DIR}/setup.mjs" "${_k8s_npm}")
set_tests_properties(k8s.setup PROPERTIES LABELS format TIMEOUT 300 FIXTURES_SETUP smiled_k8s_npm)
add_test(NAME k8s.validate
         COMMAND "${SMILED_NODE_K8S}" "${CMAKE_CURRENT_SOURCE_DIR}/validate.mjs" "${_k8s_npm}/node_modules"
                 "${CMAKE_SOURCE_DIR}")
set_tests_properties(k8s.validate PROPERTIES LABELS format TIMEOUT 60 FIXTURES_REQUIRED smiled_k8s_npm)
