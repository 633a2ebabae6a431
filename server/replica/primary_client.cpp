// The one translation unit of the replica that sees cpp-httplib (its client side).
#include "server/replica/primary_client.h"

#include <regex>
#include <utility>

#include <fmt/format.h>
#include <httplib.h>

#include "server/api/replication.h"

namespace smiled::server {

PrimaryClient::PrimaryClient(PrimaryClientOptions options, std::string origin, std::string prefix)
    : options_(std::move(options)), origin_(std::move(origin)), prefix_(std::move(prefix)) {}

Result<std::unique_ptr<PrimaryClient>> PrimaryClient::Create(PrimaryClientOptions options) {
  static const std::regex kUrl(
      R"(^(https?://[A-Za-z0-9._\-]+(:[0-9]{1,5})?|https?://\[[0-9A-Fa-f:.]+\](:[0-9]{1,5})?)(/.*)?$)");
  std::smatch m;
  if (!std::regex_match(options.base_url, m, kUrl)) {
    return Unexpected(Status::InvalidArgument(
        "must be http[s]://host[:port][/prefix], got '" + options.base_url + "'", "--replica-of"));
  }
  std::string origin = m[1].str();
  std::string prefix = m[4].str();
  while (!prefix.empty() && prefix.back() == '/') prefix.pop_back();
  return std::unique_ptr<PrimaryClient>(
      new PrimaryClient(std::move(options), std::move(origin), std::move(prefix)));
}

Result<FetchedResponse> PrimaryClient::Get(const std::string& path,
                                           const std::string& if_none_match) const {
  httplib::Client client(origin_);
  const auto timeout = options_.timeout;
  const auto sec = std::chrono::duration_cast<std::chrono::seconds>(timeout);
  const auto usec = std::chrono::duration_cast<std::chrono::microseconds>(timeout - sec);
  client.set_connection_timeout(sec.count(), usec.count());
  client.set_read_timeout(sec.count(), usec.count());
  client.set_write_timeout(sec.count(), usec.count());
  client.set_keep_alive(false);
  client.set_follow_location(false);
  httplib::Headers headers;
  if (!options_.token.empty()) headers.emplace("Authorization", "Bearer " + options_.token);
  if (!if_none_match.empty()) headers.emplace("If-None-Match", if_none_match);
  auto res = client.Get((prefix_ + path).c_str(), headers);
  if (!res) {
    return Unexpected(Status::Unavailable(
        fmt::format("GET {}{}: {}", options_.base_url, path, httplib::to_string(res.error()))));
  }
  FetchedResponse out;
  out.status = res->status;
  out.body = std::move(res->body);
  out.etag = res->get_header_value("ETag");
  out.lineage = res->get_header_value(kLineageHeader);
  return out;
}

}  // namespace smiled::server
