// server/embedded_assets.h — files compiled into the smiled binary at build time:
// the web pages under server/web/static/ (named by their relative path, e.g.
// "survey/index.html"), the SQL migrations ("migrations/0001_init.sql", in name order)
// and the OpenAPI document ("openapi.json"). See cmake/EmbedAssets.cmake.
#ifndef SMILED_SERVER_EMBEDDED_ASSETS_H_
#define SMILED_SERVER_EMBEDDED_ASSETS_H_

#include <optional>
#include <string_view>
#include <vector>

namespace smiled::server {

struct EmbeddedAsset {
  std::string_view name;
  std::string_view bytes;
};

// Every embedded file, web files first, then migrations in name order, then openapi.json.
const std::vector<EmbeddedAsset>& EmbeddedAssets();

// The third-party browser modules of server/web/package-lock.json that pages load
// ("vendor/three/build/three.module.js", ...; cmake/EmbedVendor.cmake). Empty when the
// build found them not installed.
const std::vector<EmbeddedAsset>& EmbeddedVendorAssets();

// The bytes of the embedded file `name`, or nullopt.
std::optional<std::string_view> FindEmbeddedAsset(std::string_view name);

}  // namespace smiled::server

#endif  // SMILED_SERVER_EMBEDDED_ASSETS_H_
