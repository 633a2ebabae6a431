// server/http/content_coding.h — the edge's control of cpp-httplib 0.11.4's own response
// compression (DESIGN §9). The library compresses compressible answers itself, with no
// setting: brotli at quality 11 whenever Accept-Encoding mentions "br", gzip whenever it
// mentions "gzip" (case-sensitively, q=0 or not). The edge rewrites the request before the
// library reads it (FilterAcceptEncoding, StripGzipEtags) and labels each answer the library
// will compress (LabelCompressed: Vary, and an ETag of its own for the gzip'd form).
// Internal to server/http.
#ifndef SMILED_SERVER_HTTP_CONTENT_CODING_H_
#define SMILED_SERVER_HTTP_CONTENT_CODING_H_

#include <string_view>

#include <httplib.h>

namespace smiled::server::edge {

// Rewrites the request's Accept-Encoding: coding names lower-cased, codings that mention
// "br" and codings refused with q=0 taken out. What is left decides the library's choice:
// gzip when it mentions gzip, nothing otherwise.
void FilterAcceptEncoding(httplib::Request* req);
// Whether the library will gzip a compressible answer to `req` (after FilterAcceptEncoding).
bool AcceptsGzip(const httplib::Request& req);
// Takes the gzip'd form's ETag suffix off every entity tag in If-None-Match, so handlers
// compare against their one ETag per resource.
void StripGzipEtags(httplib::Request* req);
// Labels an answer of `content_type` that the library compresses: `Vary: Accept-Encoding`
// always, and when `gzipped`, the ETag suffix inside the quotes.
void LabelCompressed(std::string_view content_type, bool gzipped, httplib::Response& res);

}  // namespace smiled::server::edge

#endif  // SMILED_SERVER_HTTP_CONTENT_CODING_H_
