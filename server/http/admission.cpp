// server/http/admission.cpp — the admission rules (see admission.h).
#include "server/http/admission.h"

#include <algorithm>
#include <cctype>
#include <cstdint>
#include <set>

#include <fmt/format.h>

#include "server/http/auth.h"
#include "server/http/problem.h"
#include "server/http/utf8_text.h"

namespace smiled::server {
namespace {

// What the headers say about the body; decides whether a rejection must close.
struct Framing {
  bool has_te = false;
  std::size_t cl_count = 0;
  bool cl_valid = true;
  std::uint64_t content_length = 0;
  bool body_pending() const { return has_te || !cl_valid || content_length > 0; }
};

Framing ReadFraming(const RequestHead& head) {
  Framing f;
  f.has_te = head.Count("Transfer-Encoding") > 0;
  f.cl_count = head.Count("Content-Length");
  if (f.cl_count == 1) {
    const std::string v = head.Value("Content-Length");
    f.cl_valid = !v.empty() && v.size() <= 18 &&
                 std::all_of(v.begin(), v.end(), [](char c) { return c >= '0' && c <= '9'; });
    if (f.cl_valid) f.content_length = std::stoull(v);
  } else if (f.cl_count > 1) {
    f.cl_valid = false;
  }
  return f;
}

// application/x-www-form-urlencoded or multipart/form-data, with or without parameters.
bool IsFormMediaType(std::string_view content_type) {
  std::string_view media = content_type.substr(0, content_type.find(';'));
  while (!media.empty() && (media.back() == ' ' || media.back() == '\t')) media.remove_suffix(1);
  while (!media.empty() && (media.front() == ' ' || media.front() == '\t')) media.remove_prefix(1);
  return EqualsIgnoreCase(media, "application/x-www-form-urlencoded") ||
         EqualsIgnoreCase(media, "multipart/form-data");
}

bool HasDotSegment(std::string_view path) {
  std::size_t start = 0;
  while (start <= path.size()) {
    const auto slash = path.find('/', start);
    const auto seg = path.substr(
        start, slash == std::string_view::npos ? std::string_view::npos : slash - start);
    if (seg == "." || seg == "..") return true;
    if (slash == std::string_view::npos) break;
    start = slash + 1;
  }
  return false;
}

// Rule 1.
std::optional<HttpResponse> CheckPath(const std::string& path, const AdmissionLimits& limits) {
  if (path.size() > limits.max_path_bytes) {
    return Problem(414, "", fmt::format("the path is longer than {} bytes", limits.max_path_bytes));
  }
  if (path.empty() || path.front() != '/') {
    return Problem(400, "", "the request target must be an absolute path");
  }
  for (char c : path) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x20 || u == 0x7f) return Problem(400, "", "the path contains control characters");
  }
  if (!IsValidUtf8(path)) return Problem(400, "", "the path is not valid UTF-8");
  // C1 controls (U+0080..U+009F, UTF-8 C2 80..C2 9F): U+009B is an 8-bit CSI.
  for (std::size_t i = 0; i + 1 < path.size(); ++i) {
    const auto lead = static_cast<unsigned char>(path[i]);
    const auto next = static_cast<unsigned char>(path[i + 1]);
    if (lead == 0xc2 && next >= 0x80 && next <= 0x9f) {
      return Problem(400, "", "the path contains control characters");
    }
  }
  if (HasDotSegment(path)) return Problem(400, "", "the path contains '.' or '..' segments");
  return std::nullopt;
}

// A token (RFC 9110 §5.6.2): a field name, so no whitespace before the colon (RFC 9112 §5.1).
bool IsToken(std::string_view s) {
  static constexpr std::string_view kSpecials = "!#$%&'*+-.^_`|~";
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) {
    const auto u = static_cast<unsigned char>(c);
    return (u < 0x80 && std::isalnum(u) != 0) || kSpecials.find(c) != std::string_view::npos;
  });
}

// No CTL but HTAB in a field value (RFC 9110 §5.5: NUL, CR, LF are never allowed).
bool HasControlBytes(std::string_view v) {
  return std::any_of(v.begin(), v.end(), [](char c) {
    const auto u = static_cast<unsigned char>(c);
    return (u < 0x20 && c != '\t') || u == 0x7f;
  });
}

// uri-host [":" port] (RFC 3986 §3.2.2): reg-name characters, or an IP-literal in brackets.
bool IsHostValue(std::string_view v) {
  static constexpr std::string_view kRegName = "-._~%!$&'()*+,;=";
  std::string_view host = v, port;
  if (!v.empty() && v.front() == '[') {
    const auto close = v.find(']');
    if (close == std::string_view::npos) return false;
    host = v.substr(1, close - 1);
    const std::string_view rest = v.substr(close + 1);
    if (!rest.empty() && rest.front() != ':') return false;
    if (!rest.empty()) port = rest.substr(1);
    if (host.empty() || !std::all_of(host.begin(), host.end(), [](char c) {
          return std::isxdigit(static_cast<unsigned char>(c)) != 0 || c == ':' || c == '.';
        })) {
      return false;
    }
  } else {
    const auto colon = v.rfind(':');
    if (colon != std::string_view::npos) {
      host = v.substr(0, colon);
      port = v.substr(colon + 1);
    }
    if (!std::all_of(host.begin(), host.end(), [](char c) {
          const auto u = static_cast<unsigned char>(c);
          return (u < 0x80 && std::isalnum(u) != 0) || kRegName.find(c) != std::string_view::npos;
        })) {
      return false;
    }
  }
  return port.size() <= 5 &&
         std::all_of(port.begin(), port.end(), [](char c) { return c >= '0' && c <= '9'; });
}

// Rule 2 (httplib itself has no count limit; line length is capped at 8192).
std::optional<HttpResponse> CheckHeaders(const RequestHead& head, const AdmissionLimits& limits) {
  if (head.headers.size() > limits.max_header_count) {
    return Problem(431, "", fmt::format("more than {} header fields", limits.max_header_count));
  }
  for (const auto& [name, value] : head.headers) {
    if (!IsToken(name)) return Problem(400, "", "a header field name is not a token");
    if (HasControlBytes(value)) {
      return Problem(400, "", fmt::format("the {} header field contains control characters", name));
    }
  }
  const std::size_t hosts = head.Count("Host");
  if (hosts > 1) return Problem(400, "", "the request has more than one Host header field");
  if (hosts == 0 && head.version != "HTTP/1.0") {
    return Problem(400, "", "an HTTP/1.1 request needs a Host header field");
  }
  if (hosts == 1 && !IsHostValue(head.Value("Host"))) {
    return Problem(400, "", "the Host header field is not a host[:port]");
  }
  return std::nullopt;
}

// 405 (or 204 for OPTIONS) with the Allow list of the methods the path has.
HttpResponse NotAllowed(const std::string& method, std::set<std::string> allowed) {
  if (allowed.count("GET") != 0) allowed.insert("HEAD");
  allowed.insert("OPTIONS");
  std::string allow;
  for (const char* meth : {"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"}) {
    if (allowed.count(meth) != 0) allow += (allow.empty() ? "" : ", ") + std::string(meth);
  }
  HttpResponse r;
  if (method == "OPTIONS") {
    r.status = 204;
  } else {
    r = Problem(405, "", "method " + method + " is not allowed here");
  }
  r.headers.emplace_back("Allow", allow);
  return r;
}

// Rule 3: sets d.route and d.path_params, or returns the 404/405/204.
std::optional<HttpResponse> MatchRoute(const RequestHead& head,
                                       const std::vector<RouteEntry>& routes,
                                       AdmissionDecision& d) {
  std::smatch m;
  std::set<std::string> allowed;
  for (const auto& r : routes) {
    if (!head.path.starts_with(r.literal_prefix)) continue;  // `re` cannot match it
    if (!std::regex_match(head.path, m, r.re)) continue;
    if (r.method == head.method || (head.method == "HEAD" && r.method == "GET")) {
      d.route = &r;
      break;
    }
    allowed.insert(r.method);
  }
  if (d.route == nullptr) {
    if (allowed.empty()) return Problem(404, "", "no resource at this path");
    return NotAllowed(head.method, std::move(allowed));
  }
  d.path_params.assign(m.size() > 1 ? m.size() - 1 : 0, std::string());
  for (std::size_t i = 1; i < m.size(); ++i) d.path_params[i - 1] = m[i].str();
  return std::nullopt;
}

// Rule 4: sets d.role, or returns the 401/403.
std::optional<HttpResponse> CheckAuth(const RequestHead& head, const TokenStore& tokens,
                                      AdmissionDecision& d) {
  std::optional<std::string> authz;
  if (const std::size_t n = head.Count("Authorization"); n > 0) {
    authz = n == 1 ? head.Value("Authorization") : std::string();
  }
  const Role required = d.route->options.role;
  const AuthDecision auth = Authorize(tokens, authz, required);
  if (auth.outcome == AuthOutcome::kOk) {
    d.role = auth.role;
    return std::nullopt;
  }
  HttpResponse r;
  if (auth.outcome == AuthOutcome::kForbidden) {
    r = Problem(403, "", fmt::format("this route needs the {} role", RoleName(required)));
  } else {
    r = Problem(401, "",
                auth.outcome == AuthOutcome::kMissing
                    ? "a bearer token is required (Authorization: Bearer <token>)"
                    : "the bearer token is not valid");
  }
  r.headers.emplace_back("WWW-Authenticate", WwwAuthenticate(auth.outcome));
  return r;
}

// Rule 5.
std::optional<HttpResponse> CheckBody(const RequestHead& head, const Framing& f,
                                      const AdmissionLimits& limits, AdmissionDecision& d) {
  const RouteOptions& ro = d.route->options;
  const bool takes_body = ro.max_body_bytes > 0 && ExpectsContent(head.method);
  const std::size_t cap = std::min(ro.max_body_bytes, limits.max_body_bytes);
  if (f.has_te) {
    if (takes_body) {
      return Problem(411, "",
                     "Transfer-Encoding (chunked) request bodies are not accepted; send the body "
                     "with a Content-Length");
    }
    return Problem(413, "", "this route takes no request body");
  }
  if (!f.cl_valid) return Problem(400, "", "Content-Length must be one decimal number");
  if (head.Count("Content-Encoding") > 0) {
    HttpResponse r = Problem(
        415, "", "request bodies must not be compressed (Content-Encoding is not accepted)");
    r.headers.emplace_back("Accept-Encoding", "identity");
    return r;
  }
  if (!takes_body) {
    if (f.content_length > 0) return Problem(413, "", "this route takes no request body");
    d.assume_empty_body = f.cl_count == 0 && ExpectsContent(head.method);
    return std::nullopt;
  }
  if (f.cl_count == 0) return Problem(411, "", "this route needs a Content-Length header");
  if (f.content_length > cap) {
    return Problem(
        413, "",
        fmt::format("the body is {} bytes; this route accepts at most {}", f.content_length, cap));
  }
  // httplib would parse a form body into the query parameters; no route of ours takes one.
  if (f.content_length > 0 && head.Count("Content-Type") > 0 &&
      IsFormMediaType(head.Value("Content-Type"))) {
    return Problem(415, "",
                   "form bodies are not accepted; send application/json (or, for POST "
                   "/v1/rigs, model/gltf-binary)");
  }
  return std::nullopt;
}

}  // namespace

std::size_t RequestHead::Count(std::string_view name) const {
  return static_cast<std::size_t>(std::count_if(headers.begin(), headers.end(), [&](const auto& h) {
    return EqualsIgnoreCase(h.first, name);
  }));
}

std::string RequestHead::Value(std::string_view name) const {
  for (const auto& [k, v] : headers) {
    if (EqualsIgnoreCase(k, name)) return v;
  }
  return {};
}

bool ExpectsContent(std::string_view method) {
  return method == "POST" || method == "PUT" || method == "PATCH" || method == "DELETE" ||
         method == "PRI";
}

std::string LiteralPrefix(std::string_view pattern) {
  if (pattern.find('|') != std::string_view::npos) return "";
  constexpr std::string_view kSpecial = "\\^$.?*+()[]{}";
  const std::size_t end = std::min(pattern.find_first_of(kSpecial), pattern.size());
  std::size_t n = end;
  // A quantifier after the last literal makes it optional (or repeated).
  if (end < pattern.size() &&
      std::string_view("?*+{").find(pattern[end]) != std::string_view::npos && n > 0) {
    --n;
  }
  return std::string(pattern.substr(0, n));
}

AdmissionDecision Admit(const RequestHead& head, const std::vector<RouteEntry>& routes,
                        const TokenStore& tokens, const AdmissionLimits& limits) {
  AdmissionDecision d;
  const Framing framing = ReadFraming(head);
  std::optional<HttpResponse> problem = CheckPath(head.path, limits);
  if (!problem) problem = CheckHeaders(head, limits);
  if (!problem) problem = MatchRoute(head, routes, d);
  if (!problem) problem = CheckAuth(head, tokens, d);
  if (!problem) problem = CheckBody(head, framing, limits, d);
  if (!problem) {
    d.admitted = true;
    return d;
  }
  d.response = std::move(*problem);
  d.close_connection = framing.body_pending() || d.response.status == 411;
  d.assume_empty_body = false;
  return d;
}

}  // namespace smiled::server
