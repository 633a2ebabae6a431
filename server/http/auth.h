// server/http/auth.h — bearer tokens with roles (DESIGN §6, issue 8).
//
// A TokenStore holds the configured tokens, each with one role: admin, ingest or client.
// admin may call every route; ingest and client only routes that require them (or none).
// Tokens come from a spec string "role:token,role:token" (e.g. the SMILED_TOKENS
// environment variable) and/or a file with one "role:token" per line ('#' comments).
// Lookup compares the presented token against every configured token in constant time
// (no early exit, fixed-width comparison), so timing reveals neither which token nor
// how many leading bytes matched.
//
// Bound to loopback with no tokens the server runs open (development); bound to any other
// address without tokens it must refuse to start: CheckBindSecurity() makes that decision.
//
// Thread-safety: configure before the server starts; Lookup/Authorize are const and safe
// to call concurrently afterwards.
#ifndef SMILED_SERVER_HTTP_AUTH_H_
#define SMILED_SERVER_HTTP_AUTH_H_

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "server/http/http.h"
#include "smiled/status.h"

namespace smiled::server {

// Longest accepted token; longer ones are refused in config and never match.
inline constexpr std::size_t kMaxTokenBytes = 256;
// Tokens shorter than this are accepted but logged as weak.
inline constexpr std::size_t kMinRecommendedTokenBytes = 16;

class TokenStore {
 public:
  TokenStore() = default;

  // Adds one token. Errors (never echoing the token): unknown role is impossible here;
  // empty, too long, or characters outside RFC 6750 b64token ([A-Za-z0-9-._~+/]+=*),
  // or the same token already configured.
  Status Add(Role role, std::string token);
  // Parses "role:token[,role:token...]"; whitespace around items is ignored; an empty
  // spec adds nothing. `source` names the origin in error messages ("SMILED_TOKENS").
  Status AddFromSpec(std::string_view spec, std::string_view source = "tokens");
  // Reads a file of "role:token" lines (also accepts commas); '#' starts a comment.
  Status AddFromFile(const std::string& path);
  // Reads SMILED_TOKENS (a spec) and SMILED_TOKENS_FILE (a path), if set.
  Status AddFromEnvironment();

  bool empty() const { return entries_.empty(); }
  std::size_t size() const { return entries_.size(); }

  // The role of `token`, or nullopt. Constant time in the configured tokens' contents.
  std::optional<Role> Lookup(std::string_view token) const;

 private:
  struct Entry {
    Role role;
    std::string token;
  };
  std::vector<Entry> entries_;
};

// Constant-time equality of two strings of at most kMaxTokenBytes (longer never equal).
bool ConstantTimeEquals(std::string_view a, std::string_view b);

// The outcome of checking a request's Authorization header against a route's role.
enum class AuthOutcome {
  kOk,         // allowed; `role` is the granted role
  kMissing,    // no credentials: 401, WWW-Authenticate: Bearer realm="smiled"
  kInvalid,    // malformed header or unknown token: 401 with error="invalid_token"
  kForbidden,  // a valid token whose role is too small: 403 (error="insufficient_scope")
};

struct AuthDecision {
  AuthOutcome outcome = AuthOutcome::kOk;
  Role role = Role::kNone;  // the granted role (kAdmin in open mode)
};

// Decides access for a route requiring `required`. `authorization` is the value of the
// Authorization header (nullopt if absent). With an empty store (open mode) every
// request is allowed as admin. Public routes (kNone) never fail; a valid token on them
// still reports its role.
AuthDecision Authorize(const TokenStore& tokens, std::optional<std::string_view> authorization,
                       Role required);

// The WWW-Authenticate header value for a 401/403 outcome.
std::string WwwAuthenticate(AuthOutcome outcome);

// Whether `host` names a loopback address: "localhost", 127.0.0.0/8, ::1, ::ffff:127.x.
bool IsLoopbackHost(std::string_view host);

// The start-up rule of DESIGN §6: OK if tokens are configured, or the bind address is
// loopback (open development mode; the caller should log a warning). Otherwise
// FailedPrecondition with a message saying how to fix it.
Status CheckBindSecurity(std::string_view host, const TokenStore& tokens);

}  // namespace smiled::server

#endif  // SMILED_SERVER_HTTP_AUTH_H_
