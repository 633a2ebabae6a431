// server/http/auth.cpp — bearer tokens with roles (see auth.h).
#include "server/http/auth.h"

#include <arpa/inet.h>

#include <cctype>
#include <cstdlib>
#include <fstream>
#include <utility>

#include <spdlog/spdlog.h>

namespace smiled::server {
namespace {

std::string_view Trim(std::string_view s) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.remove_prefix(1);
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.remove_suffix(1);
  return s;
}

// RFC 6750 b64token: 1*( ALPHA / DIGIT / "-" / "." / "_" / "~" / "+" / "/" ) *"="
bool IsB64Token(std::string_view t) {
  if (t.empty()) return false;
  std::size_t i = 0;
  for (; i < t.size(); ++i) {
    const auto c = static_cast<unsigned char>(t[i]);
    if (std::isalnum(c) || c == '-' || c == '.' || c == '_' || c == '~' || c == '+' || c == '/') {
      continue;
    }
    break;
  }
  if (i == 0) return false;
  for (; i < t.size(); ++i) {
    if (t[i] != '=') return false;
  }
  return true;
}

}  // namespace

bool ConstantTimeEquals(std::string_view a, std::string_view b) {
  // Always kMaxTokenBytes iterations: the time depends on neither string's content nor
  // on the configured token's length.
  unsigned diff = a.size() != b.size() ? 1U : 0U;
  if (a.size() > kMaxTokenBytes || b.size() > kMaxTokenBytes) diff = 1U;
  for (std::size_t i = 0; i < kMaxTokenBytes; ++i) {
    const unsigned ca = i < a.size() ? static_cast<unsigned char>(a[i]) : 0U;
    const unsigned cb = i < b.size() ? static_cast<unsigned char>(b[i]) : 0U;
    diff |= ca ^ cb;
  }
  // Keep the compiler from turning the loop into an early-exit comparison.
  volatile unsigned sink = diff;
  return sink == 0U;
}

Status TokenStore::Add(Role role, std::string token) {
  if (role == Role::kNone) return Status::InvalidArgument("a token needs a role");
  if (token.empty()) return Status::InvalidArgument("empty token");
  if (token.size() > kMaxTokenBytes) {
    return Status::InvalidArgument("token longer than " + std::to_string(kMaxTokenBytes) +
                                   " bytes");
  }
  if (!IsB64Token(token)) {
    return Status::InvalidArgument(
        "token has characters outside [A-Za-z0-9-._~+/] (RFC 6750 b64token)");
  }
  for (const auto& e : entries_) {
    if (e.token == token) return Status::AlreadyExists("the same token is configured twice");
  }
  if (token.size() < kMinRecommendedTokenBytes) {
    spdlog::warn("auth: a {} token is shorter than {} characters; use long random tokens",
                 RoleName(role), kMinRecommendedTokenBytes);
  }
  entries_.push_back({role, std::move(token)});
  return Status::Ok();
}

Status TokenStore::AddFromSpec(std::string_view spec, std::string_view source) {
  std::size_t item = 0;
  while (!spec.empty()) {
    const auto comma = spec.find(',');
    std::string_view part = Trim(spec.substr(0, comma));
    spec = comma == std::string_view::npos ? std::string_view() : spec.substr(comma + 1);
    ++item;
    if (part.empty()) continue;
    const auto colon = part.find(':');
    const std::string where = std::string(source) + " item " + std::to_string(item);
    if (colon == std::string_view::npos) {
      return Status::InvalidArgument(where + ": expected role:token");
    }
    const auto role = ParseRole(Trim(part.substr(0, colon)));
    if (!role) {
      return Status::InvalidArgument(where + ": unknown role '" +
                                     std::string(Trim(part.substr(0, colon))) +
                                     "' (admin, ingest or client)");
    }
    Status s = Add(*role, std::string(Trim(part.substr(colon + 1))));
    if (!s.ok()) return Status(s.code(), where + ": " + s.message());
  }
  return Status::Ok();
}

Status TokenStore::AddFromFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return Status::NotFound("cannot read tokens file " + path);
  std::string line;
  std::size_t lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.resize(hash);
    Status s = AddFromSpec(line, path + ":" + std::to_string(lineno));
    if (!s.ok()) return s;
  }
  return Status::Ok();
}

Status TokenStore::AddFromEnvironment() {
  if (const char* spec = std::getenv("SMILED_TOKENS"); spec != nullptr) {
    Status s = AddFromSpec(spec, "SMILED_TOKENS");
    if (!s.ok()) return s;
  }
  if (const char* file = std::getenv("SMILED_TOKENS_FILE"); file != nullptr && *file != '\0') {
    Status s = AddFromFile(file);
    if (!s.ok()) return s;
  }
  return Status::Ok();
}

std::optional<Role> TokenStore::Lookup(std::string_view token) const {
  std::optional<Role> found;
  for (const auto& e : entries_) {  // no early exit
    if (ConstantTimeEquals(token, e.token)) found = e.role;
  }
  return found;
}

AuthDecision Authorize(const TokenStore& tokens, std::optional<std::string_view> authorization,
                       Role required) {
  if (tokens.empty()) return {AuthOutcome::kOk, Role::kAdmin};  // open (development) mode
  std::optional<Role> granted;
  bool malformed = false;
  if (authorization) {
    std::string_view v = Trim(*authorization);
    const auto space = v.find(' ');
    if (space == std::string_view::npos || !EqualsIgnoreCase(v.substr(0, space), "bearer")) {
      malformed = true;
    } else {
      granted = tokens.Lookup(Trim(v.substr(space + 1)));
    }
  }
  if (required == Role::kNone) return {AuthOutcome::kOk, granted.value_or(Role::kNone)};
  if (!authorization) return {AuthOutcome::kMissing, Role::kNone};
  if (malformed || !granted) return {AuthOutcome::kInvalid, Role::kNone};
  if (!RoleSatisfies(*granted, required)) return {AuthOutcome::kForbidden, *granted};
  return {AuthOutcome::kOk, *granted};
}

std::string WwwAuthenticate(AuthOutcome outcome) {
  switch (outcome) {
    case AuthOutcome::kMissing:
      return R"(Bearer realm="smiled")";
    case AuthOutcome::kInvalid:
      return R"(Bearer realm="smiled", error="invalid_token")";
    case AuthOutcome::kForbidden:
      return R"(Bearer realm="smiled", error="insufficient_scope")";
    case AuthOutcome::kOk:
      break;
  }
  return {};
}

bool IsLoopbackHost(std::string_view host) {
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  if (EqualsIgnoreCase(host, "localhost")) return true;
  const std::string h(host);
  in_addr a4{};
  if (inet_pton(AF_INET, h.c_str(), &a4) == 1) {
    return (ntohl(a4.s_addr) >> 24) == 127U;
  }
  in6_addr a6{};
  if (inet_pton(AF_INET6, h.c_str(), &a6) == 1) {
    static const unsigned char kLoop[16] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1};
    bool loop = true;
    for (int i = 0; i < 16; ++i) loop = loop && a6.s6_addr[i] == kLoop[i];
    if (loop) return true;
    // IPv4-mapped ::ffff:127.x.y.z
    bool mapped = true;
    for (int i = 0; i < 10; ++i) mapped = mapped && a6.s6_addr[i] == 0;
    mapped = mapped && a6.s6_addr[10] == 0xff && a6.s6_addr[11] == 0xff;
    return mapped && a6.s6_addr[12] == 127;
  }
  return false;
}

Status CheckBindSecurity(std::string_view host, const TokenStore& tokens) {
  if (!tokens.empty() || IsLoopbackHost(host)) return Status::Ok();
  return Status::FailedPrecondition(
      "refusing to listen on '" + std::string(host) +
      "' without authentication: no bearer tokens are configured. Set SMILED_TOKENS "
      "(e.g. \"admin:<secret>,client:<secret>\") or SMILED_TOKENS_FILE, or bind to "
      "127.0.0.1 for open development mode");
}

}  // namespace smiled::server
