// server/web/web_routes.cpp — pages, their assets and /v1/render.svg (see web_routes.h).
#include "server/web/web_routes.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <iterator>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <openssl/evp.h>

#include "server/api/api_util.h"
#include "server/embedded_assets.h"
#include "server/http/problem.h"
#include "smiled/features.h"

namespace smiled::server {
namespace {

// Security headers of the pages: everything from our own origin, nothing inline.
constexpr const char* kPageCsp =
    "default-src 'self'; img-src 'self' data: blob:; style-src 'self'; script-src 'self'; "
    "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'self'";
// The SVG is an image: no scripts, no external loads even when opened directly.
constexpr const char* kSvgCsp = "default-src 'none'; style-src 'unsafe-inline'";

constexpr std::string_view kPagePrefixes[] = {"survey/", "dashboard/", "player/", "common/",
                                              "vendor/"};
constexpr const char* kPages[] = {"survey", "dashboard", "player"};

std::uint64_t Fnv1a64(std::string_view bytes) {
  std::uint64_t h = 1469598103934665603ull;
  for (const char c : bytes) {
    h ^= static_cast<unsigned char>(c);
    h *= 1099511628211ull;
  }
  return h;
}

std::string ETagOf(std::string_view bytes) {
  char buf[24];
  std::snprintf(buf, sizeof buf, "\"%016llx\"", static_cast<unsigned long long>(Fnv1a64(bytes)));
  return buf;
}

struct Asset {
  std::string_view bytes;
  std::string etag;
};

// The page assets by name with their ETags, computed once.
const std::map<std::string, Asset, std::less<>>& PageAssets() {
  static const auto* const kAssets = [] {
    auto* m = new std::map<std::string, Asset, std::less<>>();
    for (const auto* list : {&EmbeddedAssets(), &EmbeddedVendorAssets()}) {
      for (const auto& a : *list) {
        for (const auto prefix : kPagePrefixes) {
          if (a.name.substr(0, prefix.size()) == prefix) {
            m->emplace(std::string(a.name), Asset{a.bytes, ETagOf(a.bytes)});
            break;
          }
        }
      }
    }
    return m;
  }();
  return *kAssets;
}

HttpResponse NotFound(std::string_view path) {
  return Problem(404, "Not Found", "no page or asset at " + std::string(path));
}

std::string PercentEncode(std::string_view s) {
  static constexpr char kHex[] = "0123456789ABCDEF";
  std::string out;
  for (const char ch : s) {
    const auto c = static_cast<unsigned char>(ch);
    if ((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '-' ||
        c == '_' || c == '.' || c == '~') {
      out += ch;
    } else {
      out += '%';
      out += kHex[c >> 4];
      out += kHex[c & 15];
    }
  }
  return out;
}

// The single value of query parameter `name`: nullopt when absent; an error when repeated.
Result<std::optional<std::string>> SingleQuery(const HttpRequest& request,
                                               const std::string& name) {
  const auto [first, last] = request.query.equal_range(name);
  if (first == last) return std::optional<std::string>();
  if (std::next(first) != last) {
    return Unexpected(Status::InvalidArgument("must be given at most once", "query." + name));
  }
  return std::optional<std::string>(first->second);
}

double& FeatureRef(FaceSvgInput& point, int i) {
  if (i == 0) return point.lip_corner_angle;
  if (i == 1) return point.lip_corner_extension;
  return point.dental_show;
}

void AddSvgHeaders(HttpResponse& r, const std::string& etag) {
  r.headers.emplace_back("ETag", etag);
  r.headers.emplace_back("Cache-Control", "public, max-age=86400");
  r.headers.emplace_back("Content-Security-Policy", kSvgCsp);
  r.headers.emplace_back("X-Content-Type-Options", "nosniff");
}

// Base64 of the SHA-256 of `bytes` (a CSP hash source); nullopt when libcrypto fails.
std::optional<std::string> Sha256Base64(std::string_view bytes) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  if (EVP_Digest(bytes.data(), bytes.size(), digest, &length, EVP_sha256(), nullptr) != 1) {
    return std::nullopt;
  }
  unsigned char out[4 * ((EVP_MAX_MD_SIZE + 2) / 3) + 1];
  const int n = EVP_EncodeBlock(out, digest, static_cast<int>(length));
  return std::string(reinterpret_cast<const char*>(out), static_cast<std::size_t>(n));
}

// `content_type` is that of the 200 it stands for: the edge labels a 304 of a compressible
// type like the 200 (Vary, the ETag of the gzip'd representation).
HttpResponse NotModified(const std::string& etag, std::string cache_control,
                         std::string content_type) {
  HttpResponse r = HttpResponse::Text(304, std::move(content_type), "");
  r.headers.emplace_back("ETag", etag);
  r.headers.emplace_back("Cache-Control", std::move(cache_control));
  return r;
}

HttpResponse InvalidQuery(std::vector<FieldError> errors) {
  std::string detail = "invalid query parameter";
  if (errors.size() > 1) detail += "s";
  for (std::size_t i = 0; i < errors.size(); ++i) {
    detail += (i == 0 ? ": " : "; ") + errors[i].path + " " + errors[i].message;
  }
  return Problem(422, "Unprocessable Content", detail, std::move(errors));
}

}  // namespace

std::optional<double> ParseStrictDouble(std::string_view text) {
  if (text.empty() || text.size() > 64) return std::nullopt;
  // from_chars accepts "inf", "nan" and hex digits only in forms we check for below; it
  // does not skip white space or accept a leading '+'.
  for (const char c : text) {
    const bool ok =
        (c >= '0' && c <= '9') || c == '-' || c == '.' || c == 'e' || c == 'E' || c == '+';
    if (!ok) return std::nullopt;
  }
  if (text.front() == '+') return std::nullopt;
  double value = 0.0;
  const auto [end, ec] =
      std::from_chars(text.data(), text.data() + text.size(), value, std::chars_format::general);
  if (ec != std::errc() || end != text.data() + text.size()) return std::nullopt;
  if (!std::isfinite(value)) return std::nullopt;
  return value;
}

std::string_view ContentTypeFor(std::string_view name) {
  const auto dot = name.rfind('.');
  const std::string_view ext = dot == std::string_view::npos ? "" : name.substr(dot + 1);
  if (ext == "html") return "text/html; charset=utf-8";
  if (ext == "css") return "text/css; charset=utf-8";
  if (ext == "js" || ext == "mjs") return "text/javascript; charset=utf-8";
  if (ext == "json") return "application/json";
  if (ext == "webmanifest") return "application/manifest+json";
  if (ext == "svg") return "image/svg+xml; charset=utf-8";
  if (ext == "png") return "image/png";
  if (ext == "ico") return "image/x-icon";
  if (ext == "txt") return "text/plain; charset=utf-8";
  if (ext == "woff2") return "font/woff2";
  if (ext == "wasm") return "application/wasm";
  return "application/octet-stream";
}

// The player page's policy: the pages' own, plus what three.js needs to load a game asset —
// its import map (an inline script, allowed by its SHA-256, computed from the embedded
// page), WebAssembly (the meshopt and Basis decoders) and the KTX2 decoder's worker, which
// three.js starts from a blob: URL and which inherits this policy: the Basis transcoder's
// Emscripten bindings build functions from strings, so this page alone allows
// 'unsafe-eval'. Scripts still come only from this origin.
std::string PlayerCsp() {
  static const std::string kCsp = [] {
    std::string policy = kPageCsp;
    std::string script_src = "script-src 'self' 'unsafe-eval' 'wasm-unsafe-eval'";
    const auto page = PageAssets().find(std::string_view("player/index.html"));
    if (page != PageAssets().end()) {
      const std::string_view html = page->second.bytes;
      constexpr std::string_view kOpen = "<script type=\"importmap\">";
      const auto open = html.find(kOpen);
      const auto close = html.find("</script>", open);
      if (open != std::string_view::npos && close != std::string_view::npos) {
        const std::string_view map = html.substr(open + kOpen.size(), close - open - kOpen.size());
        if (auto digest = Sha256Base64(map)) script_src += " 'sha256-" + *digest + "'";
      }
    }
    const auto at = policy.find("script-src 'self'");
    policy.replace(at, std::string_view("script-src 'self'").size(), script_src);
    return policy + "; worker-src 'self' blob:";
  }();
  return kCsp;
}

// The content type an asset is served with. Third-party modules ("vendor/...", megabytes of
// JavaScript) are served as application/javascript with a charset, a type cpp-httplib 0.11
// does not compress (it matches exact names): it would compress them again on every load
// (the compressed body is not kept), at brotli quality 11 13 s for three.core.js (1.4 MB),
// and even gzip costs more CPU per load than the ETag revalidation repeat loads get.
std::string_view VendorAwareContentType(std::string_view name) {
  const std::string_view type = ContentTypeFor(name);
  if (name.starts_with("vendor/") && type.starts_with("text/javascript")) {
    return "application/javascript; charset=utf-8";
  }
  return type;
}

HttpResponse HandleWebAsset(const HttpRequest& request) {
  const std::string& path = request.path;
  if (path.empty() || path.front() != '/') return NotFound(path);
  std::string name = path.substr(1);
  if (std::find(std::begin(kPages), std::end(kPages), name) != std::end(kPages)) {
    // Relative URLs in the page resolve against the directory: redirect, keeping the query.
    std::string location = path + "/";
    char sep = '?';
    for (const auto& [key, value] : request.query) {
      location += sep + PercentEncode(key) + "=" + PercentEncode(value);
      sep = '&';
    }
    HttpResponse r = HttpResponse::Text(308, "text/plain; charset=utf-8", location + "\n");
    r.headers.emplace_back("Location", location);
    return r;
  }
  if (name.find("..") != std::string::npos || name.find("//") != std::string::npos ||
      name.find('\\') != std::string::npos || name.find('\0') != std::string::npos) {
    return NotFound(path);
  }
  if (!name.empty() && name.back() == '/') name += "index.html";
  const auto& assets = PageAssets();
  const auto it = assets.find(name);
  if (it == assets.end()) return NotFound(path);
  const Asset& asset = it->second;
  // Names are not content-hashed, so browsers revalidate every time (cheap with the ETag).
  std::string content_type(VendorAwareContentType(name));
  if (MatchesIfNoneMatch(request, asset.etag)) {
    return NotModified(asset.etag, "no-cache", std::move(content_type));
  }
  HttpResponse r = HttpResponse::Text(200, std::move(content_type), std::string(asset.bytes));
  r.headers.emplace_back("ETag", asset.etag);
  r.headers.emplace_back("Cache-Control", "no-cache");
  r.headers.emplace_back("X-Content-Type-Options", "nosniff");
  if (name.size() >= 5 && name.substr(name.size() - 5) == ".html") {
    r.headers.emplace_back("Content-Security-Policy",
                           name == "player/index.html" ? PlayerCsp() : std::string(kPageCsp));
    r.headers.emplace_back("Referrer-Policy", "no-referrer");
    r.headers.emplace_back("X-Frame-Options", "DENY");
  }
  return r;
}

Result<FaceSvgOptions> ParseFaceSvgOptions(const HttpRequest& request) {
  FaceSvgOptions options;
  auto size = SingleQuery(request, "size");
  if (!size) return Unexpected(size.error());
  if (*size) {
    const std::string& text = **size;
    int value = 0;
    const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
    if (text.empty() || ec != std::errc() || end != text.data() + text.size()) {
      return Unexpected(Status::InvalidArgument("must be an integer (pixels)", "query.size"));
    }
    options.size_px = value;
  }
  for (const char* name : {"title", "label", "background"}) {
    auto value = SingleQuery(request, name);
    if (!value) return Unexpected(value.error());
    if (!*value) continue;
    if (std::string_view(name) == "title") options.title = **value;
    if (std::string_view(name) == "label") options.label = **value;
    if (std::string_view(name) == "background") options.background = **value;
  }
  if (Status st = ValidateFaceSvgOptions(options); !st.ok()) {
    return Unexpected(st.WithFieldPrefix("query"));
  }
  return options;
}

namespace {

// The SVG once the query is known to be valid.
HttpResponse SvgReply(const HttpRequest& request, const FaceSvgInput& point,
                      std::string_view default_title) {
  auto options = ParseFaceSvgOptions(request);
  if (!options) {
    return InvalidQuery({FieldError{options.error().field(), options.error().message()}});
  }
  if (options->title.empty()) options->title = std::string(default_title);
  std::string svg = RenderFaceSvg(point, *options);
  const std::string etag = ETagOf(svg);
  constexpr const char* kSvgType = "image/svg+xml; charset=utf-8";
  if (MatchesIfNoneMatch(request, etag))
    return NotModified(etag, "public, max-age=86400", kSvgType);
  HttpResponse r = HttpResponse::Text(200, kSvgType, std::move(svg));
  AddSvgHeaders(r, etag);
  return r;
}

}  // namespace

HttpResponse FaceSvgResponse(const HttpRequest& request, const FaceSvgInput& point,
                             std::string_view default_title) {
  // Unknown (or repeated) parameters are a 422, as on every /v1/ route (issue 14).
  if (Status s = CheckQuery(request, {"size", "title", "label", "background"}); !s.ok()) {
    return InvalidQuery({FieldError{s.field(), s.message()}});
  }
  return SvgReply(request, point, default_title);
}

HttpResponse HandleRenderSvg(const HttpRequest& request) {
  std::vector<FieldError> errors;
  if (Status s = CheckQuery(request, {kFeatureNames[0], kFeatureNames[1], kFeatureNames[2], "size",
                                      "title", "label", "background"});
      !s.ok()) {
    errors.push_back({s.field(), s.message()});
  }
  FaceSvgInput point;
  for (int i = 0; i < 3; ++i) {
    const std::string name(kFeatureNames[static_cast<std::size_t>(i)]);
    const std::string field = "query." + name;
    auto value = SingleQuery(request, name);
    if (!value) {
      errors.push_back({field, value.error().message()});
      continue;
    }
    if (!*value) {
      errors.push_back({field, "is required"});
      continue;
    }
    const auto number = ParseStrictDouble(**value);
    if (!number) {
      errors.push_back({field, "must be a finite decimal number"});
      continue;
    }
    // Range check of this field alone, so that every bad field is reported.
    FaceSvgInput probe;
    FeatureRef(probe, i) = *number;
    if (Status st = ValidateFaceSvgInput(probe); !st.ok()) {
      errors.push_back({field, st.message()});
      continue;
    }
    FeatureRef(point, i) = *number;
  }
  auto options = ParseFaceSvgOptions(request);
  if (!options) errors.push_back({options.error().field(), options.error().message()});
  if (!errors.empty()) {
    // A repeated parameter is named by CheckQuery and by its own parse: list it once.
    std::vector<FieldError> unique;
    for (FieldError& e : errors) {
      const bool listed = std::any_of(unique.begin(), unique.end(),
                                      [&](const FieldError& u) { return u.path == e.path; });
      if (!listed) unique.push_back(std::move(e));
    }
    return InvalidQuery(std::move(unique));
  }
  return SvgReply(request, point, "");
}

void RegisterWebRoutes(HttpServer& server) {
  // One route per OpenAPI path template (metrics and `smiled routes` use the template);
  // every pattern captures the page path the handler serves.
  for (const char* page : kPages) {
    const std::string p(page);
    server.Route("GET", "/(" + p + ")", PublicRoute("/" + p), HandleWebAsset);
    server.Route("GET", "/(" + p + "/)", PublicRoute("/" + p + "/"), HandleWebAsset);
    server.Route("GET", "/(" + p + "/.+)", PublicRoute("/" + p + "/{asset}"), HandleWebAsset);
  }
  server.Route("GET", "/(common/.+)", PublicRoute("/common/{asset}"), HandleWebAsset);
  server.Route("GET", "/(vendor/.+)", PublicRoute("/vendor/{asset}"), HandleWebAsset);
  RouteOptions render;
  render.metric_name = "/v1/render.svg";
  server.Route("GET", "/v1/render\\.svg", render, HandleRenderSvg);
}

}  // namespace smiled::server
