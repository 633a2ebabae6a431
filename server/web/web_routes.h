// server/web/web_routes.h — the pages served by smiled itself and the face renderer:
//   GET /survey, /dashboard          → 308 to the same path with a trailing slash (query kept)
//   GET /survey/, /dashboard/        → the page's index.html
//   GET /survey/*, /dashboard/*, /common/*
//                                    → the embedded file (server/web/static/<path>) with its
//                                      content type, a strong ETag (content hash),
//                                      If-None-Match → 304, Cache-Control: no-cache;
//                                      /survey/sw.js is the survey's service worker: served
//                                      from /survey/, its scope is /survey/ (no
//                                      Service-Worker-Allowed header is needed)
//   GET /v1/render.svg?lip_corner_angle=&lip_corner_extension=&dental_show=[&size=&title=
//                     &label=&background=]
//                                    → image/svg+xml from RenderFaceSvg; 422 problem+json
//                                      naming every bad query field
// All of them are public (Role::kNone): the pages carry no data, and an <img> cannot send a
// bearer token. The pages themselves send `Authorization: Bearer` on their API calls when
// given a token (?token= or localStorage).
//
// Thread-safety: the handlers are pure functions of the request and the embedded assets.
#ifndef SMILED_SERVER_WEB_WEB_ROUTES_H_
#define SMILED_SERVER_WEB_WEB_ROUTES_H_

#include <optional>
#include <string>
#include <string_view>

#include "server/http/http.h"
#include "server/http/http_server.h"
#include "server/render/face_svg.h"
#include "smiled/status.h"

namespace smiled::server {

// Registers the routes listed above on `server` (before Listen()).
void RegisterWebRoutes(HttpServer& server);

// The handlers, exposed for tests and for the integrator's own routes.
HttpResponse HandleWebAsset(const HttpRequest& request);   // /survey/..., /dashboard/...
HttpResponse HandleRenderSvg(const HttpRequest& request);  // /v1/render.svg

// Parses the rendering options of a query (size, title, label, background), strictly:
// a malformed or repeated value is an InvalidArgument naming "query.<name>". Absent
// fields keep FaceSvgOptions' defaults.
Result<FaceSvgOptions> ParseFaceSvgOptions(const HttpRequest& request);

// The answer for a face image that a route has already resolved to a point — what
// `GET /v1/faces/{id}.svg` needs: parses the options from the query, renders, and sets the
// content type, ETag (If-None-Match → 304) and cache headers. `default_title` is used when
// the query has no title (e.g. "Face f017"). 422 problem+json for bad options.
HttpResponse FaceSvgResponse(const HttpRequest& request, const FaceSvgInput& point,
                             std::string_view default_title = {});

// Strict decimal number: the whole string, no spaces, no hex, at most 64 characters,
// finite (NaN and infinities are rejected). nullopt when not such a number.
std::optional<double> ParseStrictDouble(std::string_view text);

// The content type for a file name by its extension ("text/html; charset=utf-8", ...).
std::string_view ContentTypeFor(std::string_view name);

}  // namespace smiled::server

#endif  // SMILED_SERVER_WEB_WEB_ROUTES_H_
