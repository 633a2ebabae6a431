// server/http/request_id.cpp — see request_id.h.
#include "server/http/request_id.h"

#include <cctype>
#include <random>

#include <fmt/format.h>

namespace smiled::server {

std::string NewRequestId() {
  thread_local std::mt19937_64 rng{[] {
    std::random_device rd;
    std::seed_seq seq{rd(), rd(), rd(), rd()};
    return std::mt19937_64(seq);
  }()};
  return fmt::format("{:016x}{:016x}", rng(), rng());
}

bool ValidRequestId(std::string_view id) {
  if (id.empty() || id.size() > 128) return false;
  for (char c : id) {
    const auto u = static_cast<unsigned char>(c);
    if (!(std::isalnum(u) || c == '-' || c == '_' || c == '.' || c == ':')) return false;
  }
  return true;
}

}  // namespace smiled::server
