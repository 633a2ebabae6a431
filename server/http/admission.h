// server/http/admission.h — the edge's admission decision: a pure function of the request
// head, the route table, the bearer tokens and the limits (no sockets, no clock, no
// randomness), so every rule is unit-tested in tests/server/admission_test.cpp.
//
// The rules, in order (the first that fails answers):
//  1. path: at most max_path_bytes (414), absolute, no control characters (C0, DEL, C1),
//     valid UTF-8, no "." / ".." segments (400);
//  2. headers: at most max_header_count fields (431); every field name a token and no
//     control byte but HTAB in a value (400, RFC 9110 §5.5, RFC 9112 §5.1); exactly one
//     Host on HTTP/1.1, at most one on HTTP/1.0, and its value a host[:port] (400, RFC 9112
//     §3.2);
//  3. route: none at the path (404), the path exists for other methods (405 with Allow;
//     OPTIONS gets 204 with Allow);
//  4. bearer token grants the route's role (401 with WWW-Authenticate, or 403);
//  5. framing, from the headers only (the body is not read yet): Transfer-Encoding (411 on
//     body routes, else 413), one decimal Content-Length (400), no Content-Encoding (415),
//     Content-Length present on body routes (411) and within the cap (413), no form body
//     (415), no body on routes that take none (413).
//
//   AdmissionDecision d = Admit(head, routes, tokens, limits);
//   if (!d.admitted) return Send(d.response, /*close=*/d.close_connection);
#ifndef SMILED_SERVER_HTTP_ADMISSION_H_
#define SMILED_SERVER_HTTP_ADMISSION_H_

#include <cstddef>
#include <optional>
#include <regex>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "server/http/http.h"

namespace smiled::server {

class TokenStore;

// One registered route. `method` is upper case; `re` matches the whole decoded path and
// its capture groups become the path parameters.
struct RouteEntry {
  std::string method;
  std::string pattern;
  std::regex re;
  // Text every path `re` matches starts with (LiteralPrefix(pattern)): a path without it is
  // not run through `re`. Empty: every path is.
  std::string literal_prefix;
  RouteOptions options;  // options.metric_name is never empty (the pattern by default)
  Handler handler;
};

// The literal text an ECMAScript `pattern`, matched against a whole string, requires that
// string to start with: its characters up to the first special one, less the last when a
// quantifier follows it; empty when the pattern has an alternation ('|') anywhere.
std::string LiteralPrefix(std::string_view pattern);

// What admission looks at: the request line and the header fields as received (names in
// any case, repeated fields repeated). Headers the library injects are not in `headers`.
struct RequestHead {
  std::string method;   // as sent (a token; httplib has checked nothing else)
  std::string path;     // percent-decoded
  std::string version;  // "HTTP/1.1" or "HTTP/1.0"
  std::vector<std::pair<std::string, std::string>> headers;

  // Fields named `name` (case-insensitive), and the value of the first one ("" if none).
  std::size_t Count(std::string_view name) const;
  std::string Value(std::string_view name) const;
};

struct AdmissionLimits {
  std::size_t max_path_bytes = 2048;
  std::size_t max_header_count = 100;
  std::size_t max_body_bytes = 8 << 20;  // a route's own cap may be smaller
};

struct AdmissionDecision {
  bool admitted = false;
  // The answer when not admitted: problem+json, or 204 + Allow for OPTIONS.
  HttpResponse response;
  // Not admitted and a body may follow unread: answer with Connection: close (and drain).
  bool close_connection = false;
  // The matched route (set from rule 4 on, also when rules 4–5 reject), its captures, and
  // the role the token granted (when admitted).
  const RouteEntry* route = nullptr;
  std::vector<std::string> path_params;
  Role role = Role::kNone;
  // Admitted with no Content-Length on POST/PUT/PATCH/DELETE: the server must treat the
  // body as empty (else the library would read until EOF).
  bool assume_empty_body = false;
};

AdmissionDecision Admit(const RequestHead& head, const std::vector<RouteEntry>& routes,
                        const TokenStore& tokens, const AdmissionLimits& limits);

// The methods whose requests may carry content (POST, PUT, PATCH, DELETE, PRI).
bool ExpectsContent(std::string_view method);

}  // namespace smiled::server

#endif  // SMILED_SERVER_HTTP_ADMISSION_H_
