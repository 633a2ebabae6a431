#include "server/embedded_assets.h"

namespace smiled::server {

std::optional<std::string_view> FindEmbeddedAsset(std::string_view name) {
  for (const auto& asset : EmbeddedAssets()) {
    if (asset.name == name) return asset.bytes;
  }
  return std::nullopt;
}

}  // namespace smiled::server
