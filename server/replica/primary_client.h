// server/replica/primary_client.h — the replica's HTTP client for its primary (DESIGN §10):
// plain GETs with an optional If-None-Match and bearer token, behind smiled's own types
// (cpp-httplib stays in primary_client.cpp, as the server side keeps it in http_server.cpp).
//
// Thread-safety: Get() may be called concurrently; each call opens its own connection
// (a replica asks a few small questions a second at most: no pool is worth its state).
#ifndef SMILED_SERVER_REPLICA_PRIMARY_CLIENT_H_
#define SMILED_SERVER_REPLICA_PRIMARY_CLIENT_H_

#include <chrono>
#include <memory>
#include <string>

#include "smiled/status.h"

namespace smiled::server {

struct PrimaryClientOptions {
  // The primary's base URL: http[s]://host[:port][/prefix]; a trailing '/' is ignored.
  std::string base_url;
  // Sent as "Authorization: Bearer <token>" when non-empty.
  std::string token;
  // Connect, read and write timeout of one request.
  std::chrono::milliseconds timeout{3000};
};

struct FetchedResponse {
  int status = 0;
  std::string body;
  std::string etag;     // the ETag header, empty when absent
  std::string lineage;  // the X-Smiled-Lineage header (a snapshot's database), or empty
};

class PrimaryClient {
 public:
  // Errors: InvalidArgument naming --replica-of when the URL is not http(s)://host[:port].
  static Result<std::unique_ptr<PrimaryClient>> Create(PrimaryClientOptions options);

  // GET base_url + `path` (which starts with '/'). Any HTTP answer is a value; errors:
  // Unavailable when no answer arrived (refused, timed out, reset), naming the reason.
  Result<FetchedResponse> Get(const std::string& path, const std::string& if_none_match = {}) const;

  // The base URL as configured (for logs and problem details).
  const std::string& base_url() const { return options_.base_url; }

 private:
  PrimaryClient(PrimaryClientOptions options, std::string origin, std::string prefix);

  const PrimaryClientOptions options_;
  const std::string origin_;  // scheme://host[:port]
  const std::string prefix_;  // path prefix without the trailing '/', often empty
};

}  // namespace smiled::server

#endif  // SMILED_SERVER_REPLICA_PRIMARY_CLIENT_H_
