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

add_library(smiled_server_lib STATIC ${SMILED_SERVER_SOURCES} "${SMILED_EMBED_OUT}")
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
