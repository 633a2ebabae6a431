# smiled_server_lib: HTTP edge, JSON mapping, storage, trainer, web assets.
# smiled: the executable (main.cpp only wires the pieces together).
file(GLOB_RECURSE SMILED_SERVER_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.cpp")
list(REMOVE_ITEM SMILED_SERVER_SOURCES "${CMAKE_CURRENT_SOURCE_DIR}/main.cpp")

# Web pages, the OpenAPI document and the SQL migrations are embedded into the binary at
# build time (no files to ship, nothing downloaded).
file(GLOB_RECURSE SMILED_WEB_FILES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/web/static/*")
file(GLOB SMILED_MIGRATION_FILES CONFIGURE_DEPENDS "${CMAKE_SOURCE_DIR}/migrations/*.sql")
set(SMILED_PROTO_FILES "${CMAKE_SOURCE_DIR}/proto/openapi.json")
set(SMILED_EMBED_OUT "${CMAKE_CURRENT_BINARY_DIR}/embedded_assets_data.cpp")
set(SMILED_EMBED_INPUTS "${CMAKE_CURRENT_BINARY_DIR}/embed_inputs.cmake")
file(WRITE "${SMILED_EMBED_INPUTS}.tmp"
     "set(WEB_ROOT [[${CMAKE_CURRENT_SOURCE_DIR}/web/static]])\n"
     "set(WEB_FILES [[${SMILED_WEB_FILES}]])\n"
     "set(MIGRATION_FILES [[${SMILED_MIGRATION_FILES}]])\n"
     "set(PROTO_FILES [[${SMILED_PROTO_FILES}]])\n")
file(COPY_FILE "${SMILED_EMBED_INPUTS}.tmp" "${SMILED_EMBED_INPUTS}" ONLY_IF_DIFFERENT)
add_custom_command(
  OUTPUT "${SMILED_EMBED_OUT}"
  COMMAND ${CMAKE_COMMAND} "-DOUT=${SMILED_EMBED_OUT}" "-DINPUTS=${SMILED_EMBED_INPUTS}"
          -P "${CMAKE_SOURCE_DIR}/cmake/EmbedAssets.cmake"
  DEPENDS ${SMILED_WEB_FILES} ${SMILED_MIGRATION_FILES} ${SMILED_PROTO_FILES}
          "${CMAKE_SOURCE_DIR}/cmake/EmbedAssets.cmake" "${SMILED_EMBED_INPUTS}"
  COMMENT "Embedding web assets, migrations and the OpenAPI document"
  VERBATIM)

# three.js for the animation player page (server/web/static/player/): the npm package of
# server/web/package-lock.json, installed into server/web/node_modules by
# scripts/install-deps.sh, and the files the page loads embedded as "vendor/three/<path>"
# (cmake/EmbedVendor.cmake). Without it a developer build still works (the player page then
# says that three.js is missing), but SMILED_REQUIRE_PLAYER=ON, which scripts/dev.sh and
# docker/Dockerfile set for every build they ship or test, makes it a configure error.
option(SMILED_REQUIRE_PLAYER "Fail the configure when three.js for the player page is missing" OFF)
set(SMILED_THREE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/web/node_modules/three" CACHE PATH
    "three.js npm package embedded for the player page (scripts/install-deps.sh installs it)")
set(SMILED_THREE_FILES
    build/three.module.js build/three.core.js
    examples/jsm/loaders/GLTFLoader.js examples/jsm/loaders/KTX2Loader.js
    examples/jsm/utils/BufferGeometryUtils.js examples/jsm/utils/SkeletonUtils.js
    examples/jsm/utils/WorkerPool.js examples/jsm/math/ColorSpaces.js
    examples/jsm/libs/meshopt_decoder.module.js examples/jsm/libs/ktx-parse.module.js
    examples/jsm/libs/zstddec.module.js examples/jsm/libs/basis/basis_transcoder.js
    examples/jsm/libs/basis/basis_transcoder.wasm examples/jsm/controls/OrbitControls.js
    LICENSE)
set(SMILED_VENDOR_ENTRIES "")
set(SMILED_VENDOR_PATHS "")
if(EXISTS "${SMILED_THREE_DIR}/package.json")
  foreach(f IN LISTS SMILED_THREE_FILES)
    if(NOT EXISTS "${SMILED_THREE_DIR}/${f}")
      message(FATAL_ERROR "three.js at ${SMILED_THREE_DIR} has no ${f} (run scripts/install-deps.sh)")
    endif()
    list(APPEND SMILED_VENDOR_ENTRIES "vendor/three/${f}=${SMILED_THREE_DIR}/${f}")
    list(APPEND SMILED_VENDOR_PATHS "${SMILED_THREE_DIR}/${f}")
  endforeach()
elseif(SMILED_REQUIRE_PLAYER)
  message(FATAL_ERROR "three.js is not installed at ${SMILED_THREE_DIR}: run "
                      "scripts/install-deps.sh build (SMILED_REQUIRE_PLAYER is ON)")
else()
  message(WARNING "three.js is not installed at ${SMILED_THREE_DIR} (scripts/install-deps.sh "
                  "installs it): the player page will be served without it")
endif()
set(SMILED_VENDOR_OUT "${CMAKE_CURRENT_BINARY_DIR}/embedded_vendor_data.cpp")
set(SMILED_VENDOR_INPUTS "${CMAKE_CURRENT_BINARY_DIR}/embed_vendor_inputs.cmake")
file(WRITE "${SMILED_VENDOR_INPUTS}.tmp" "set(VENDOR_FILES [[${SMILED_VENDOR_ENTRIES}]])\n")
file(COPY_FILE "${SMILED_VENDOR_INPUTS}.tmp" "${SMILED_VENDOR_INPUTS}" ONLY_IF_DIFFERENT)
add_custom_command(
  OUTPUT "${SMILED_VENDOR_OUT}"
  COMMAND ${CMAKE_COMMAND} "-DOUT=${SMILED_VENDOR_OUT}" "-DINPUTS=${SMILED_VENDOR_INPUTS}"
          -P "${CMAKE_SOURCE_DIR}/cmake/EmbedVendor.cmake"
  DEPENDS ${SMILED_VENDOR_PATHS} "${CMAKE_SOURCE_DIR}/cmake/EmbedVendor.cmake"
          "${SMILED_VENDOR_INPUTS}"
  COMMENT "Embedding the player page's three.js"
  VERBATIM)
set_source_files_properties("${SMILED_VENDOR_OUT}" PROPERTIES OBJECT_DEPENDS
                            "${SMILED_VENDOR_PATHS}")

add_library(smiled_server_lib STATIC ${SMILED_SERVER_SOURCES} "${SMILED_EMBED_OUT}"
                                     "${SMILED_VENDOR_OUT}")
target_include_directories(smiled_server_lib PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/..")
target_link_libraries(smiled_server_lib
  PUBLIC smiled_core nlohmann_json::nlohmann_json spdlog::spdlog fmt::fmt SQLite::SQLite3
         Threads::Threads
  PRIVATE PkgConfig::HTTPLIB smiled::date smiled::utfcpp OpenSSL::Crypto)
smiled_target_defaults(smiled_server_lib)

add_executable(smiled main.cpp)
target_link_libraries(smiled PRIVATE smiled_server_lib CLI11::CLI11)
smiled_target_defaults(smiled)
install(TARGETS smiled RUNTIME DESTINATION bin)
