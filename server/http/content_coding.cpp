// server/http/content_coding.cpp — see content_coding.h.
#include "server/http/content_coding.h"

#include <algorithm>
#include <cctype>
#include <cstddef>
#include <string>

namespace smiled::server::edge {
namespace {

// The content types cpp-httplib 0.11.4 compresses (detail::can_compress_content_type: exact
// names, so "image/svg+xml; charset=utf-8" is not one of them). The edge needs the same
// answer before the library compresses, to label the answer (see Write).
bool LibraryCompresses(std::string_view content_type) {
  return (content_type.rfind("text/", 0) == 0 && content_type != "text/event-stream") ||
         content_type == "image/svg+xml" || content_type == "application/javascript" ||
         content_type == "application/json" || content_type == "application/xml" ||
         content_type == "application/xhtml+xml";
}

// A gzip'd answer is another representation of the resource (RFC 9110 8.8.3): it needs its
// own strong validator, and caches must key on Accept-Encoding. So an answer the library
// will compress gets `Vary: Accept-Encoding` (whether or not this request asked for gzip),
// and, when it is gzip'd, its ETag gets the suffix kGzipEtagSuffix inside the quotes. The
// edge takes the suffix off If-None-Match again before a handler compares (AdmitHook), so
// handlers keep one ETag per resource.
constexpr std::string_view kGzipEtagSuffix = "-gzip";

// Whether an Accept-Encoding coding ("gzip;q=0", "br") carries q=0, "not acceptable" (RFC
// 9110 12.4.2).
bool RefusedCoding(std::string_view coding) {
  const std::size_t semi = coding.find(';');
  if (semi == std::string_view::npos) return false;
  std::string_view q = coding.substr(semi + 1);
  while (!q.empty() && (q.front() == ' ' || q.front() == '\t')) q.remove_prefix(1);
  if (q.size() < 2 || (q[0] != 'q' && q[0] != 'Q') || q[1] != '=') return false;
  q.remove_prefix(2);
  while (!q.empty() && (q.back() == ' ' || q.back() == '\t')) q.remove_suffix(1);
  if (q.empty() || q.front() != '0') return false;
  return q.find_first_not_of("0.", 1) == std::string_view::npos;
}

}  // namespace

// cpp-httplib 0.11.4 compresses text, SVG and JSON answers itself: brotli at its slowest
// quality (11) whenever Accept-Encoding contains "br" anywhere (a 116 KB animation took
// 0.56 s instead of 0.05 s, a 1 MB script 13 s), else gzip whenever it contains "gzip", q=0
// or not. It has no setting for that, so the edge rewrites the request's Accept-Encoding
// before the library reads it: codings that mention "br" and codings refused with q=0 are
// taken out. Those answers are then gzip'd (zlib's default level) when the client accepts
// gzip, and sent as they are otherwise.
void FilterAcceptEncoding(httplib::Request* req) {
  const auto [first, last] = req->headers.equal_range("Accept-Encoding");
  for (auto it = first; it != last; ++it) {
    std::string kept;
    std::string_view rest = it->second;
    while (!rest.empty()) {
      const std::size_t comma = rest.find(',');
      const std::string_view coding = rest.substr(0, comma);
      rest = comma == std::string_view::npos ? std::string_view{} : rest.substr(comma + 1);
      // Coding names are case-insensitive (RFC 9110 8.4.1); the library matches "gzip" only.
      std::string lower(coding);
      std::transform(lower.begin(), lower.end(), lower.begin(),
                     [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
      if (lower.find("br") != std::string::npos || RefusedCoding(lower)) continue;
      if (!kept.empty()) kept += ',';
      kept += lower;
    }
    it->second = kept;
  }
}

bool AcceptsGzip(const httplib::Request& req) {
  return req.get_header_value("Accept-Encoding").find("gzip") != std::string::npos;
}

// Takes kGzipEtagSuffix off every entity tag in If-None-Match (see LabelCompressed).
void StripGzipEtags(httplib::Request* req) {
  const std::string tagged = std::string(kGzipEtagSuffix) + '"';
  const auto [first, last] = req->headers.equal_range("If-None-Match");
  for (auto it = first; it != last; ++it) {
    for (std::size_t at = it->second.find(tagged); at != std::string::npos;
         at = it->second.find(tagged, at)) {
      it->second.erase(at, kGzipEtagSuffix.size());
    }
  }
}

void LabelCompressed(std::string_view content_type, bool gzipped, httplib::Response& res) {
  if (!LibraryCompresses(content_type)) return;
  const std::string vary = res.get_header_value("Vary");
  if (vary.empty()) {
    res.set_header("Vary", "Accept-Encoding");
  } else if (vary.find("Accept-Encoding") == std::string::npos) {
    res.headers.erase("Vary");
    res.set_header("Vary", vary + ", Accept-Encoding");
  }
  if (!gzipped) return;
  std::string etag = res.get_header_value("ETag");
  if (etag.size() < 2 || etag.back() != '"') return;
  etag.insert(etag.size() - 1, kGzipEtagSuffix);
  res.headers.erase("ETag");
  res.set_header("ETag", etag);
}

}  // namespace smiled::server::edge
