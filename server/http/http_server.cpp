// server/http/http_server.cpp — the HTTP edge on cpp-httplib 0.11.4 (see http_server.h):
// configuration, binding, and the library hooks that glue admission, dispatch, errors,
// response headers and the access log together.
//
// The pieces (each in its own file):
//  - edge_transport.*: socket stream, lingering close, bounded worker pool;
//  - httplib_override.*: the connection loop that replaces httplib's private
//    process_and_close_socket() (the only reach into the library's internals);
//  - admission.*: the pure admit-or-problem decision;
//  - access_log.*: request metrics and the access-log line.
//
// How the hooks sit on the library (0.11.4 semantics, checked against its source):
//  - process_request() parses the request line and headers, calls the Expect: 100-continue
//    handler, then routing(): the pre-routing handler runs BEFORE the body is read, so
//    admission (route, auth, framing, caps) runs in AdmitHook(), called from both;
//  - write_response_core() calls the error handler for every status >= 400 (also ours:
//    it must leave bodies alone), then the post-routing handler, writes, then the logger.
#include "server/http/http_server.h"

#include <netdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <mutex>
#include <regex>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <httplib.h>
#include <spdlog/spdlog.h>

#include "server/http/access_log.h"
#include "server/http/admission.h"
#include "server/http/auth.h"
#include "server/http/content_coding.h"
#include "server/http/edge_transport.h"
#include "server/http/httplib_override.h"
#include "server/http/problem.h"
#include "server/http/request_id.h"
#include "server/metrics/metrics.h"

namespace smiled::server {
namespace {

using edge::AcceptsGzip;
using edge::Clock;
using edge::ConnStream;
using edge::CurrentRequest;
using edge::EdgeStats;
using edge::FilterAcceptEncoding;
using edge::LabelCompressed;
using edge::RequestState;
using edge::StripGzipEtags;
using edge::ToMillis;
using std::chrono::milliseconds;

constexpr const char* kMatchAll = "[\\s\\S]*";
// Headers cpp-httplib adds to every request (a client may send them too: never trusted).
constexpr std::string_view kInjectedHeaders[] = {"REMOTE_ADDR", "REMOTE_PORT", "LOCAL_ADDR",
                                                 "LOCAL_PORT"};

milliseconds Effective(milliseconds fine, std::chrono::seconds coarse) {
  return fine.count() > 0 ? fine : std::chrono::duration_cast<milliseconds>(coarse);
}

bool IsInjectedHeader(std::string_view name) {
  for (auto h : kInjectedHeaders) {
    if (EqualsIgnoreCase(name, h)) return true;
  }
  return false;
}

// The admission input from httplib's parsed request (without the injected headers).
RequestHead HeadOf(const httplib::Request& req) {
  RequestHead head;
  head.method = req.method;
  head.path = req.path;
  head.version = req.version;
  for (const auto& [k, v] : req.headers) {
    if (!IsInjectedHeader(k)) head.headers.emplace_back(k, v);
  }
  return head;
}

// ---------------------------------------------------------------------------------------
// Everything the edge knows; HttpServer::Impl is this.
class EdgeCore : public edge::ConnectionHost {
 public:
  EdgeCore(HttpServerOptions options, std::shared_ptr<Metrics> metrics)
      : opts_(std::move(options)),
        metrics_(metrics ? std::move(metrics) : std::make_shared<Metrics>()),
        stats_(std::make_shared<EdgeStats>()),
        tokens_(std::make_shared<TokenStore>()),
        keep_alive_ms_(ToMillis(Effective(opts_.keep_alive_timeout_ms, opts_.keep_alive_timeout))),
        read_ms_(ToMillis(Effective(opts_.read_timeout_ms, opts_.read_timeout))),
        write_ms_(ToMillis(Effective(opts_.write_timeout_ms, opts_.write_timeout))),
        lingerer_(opts_.linger, stats_),
        svr_(this) {
    Configure();
  }

  std::vector<RouteInfo> Routes() const {
    std::vector<RouteInfo> out;
    for (const RouteEntry& r : routes_) {
      out.push_back({r.method, r.options.metric_name, r.options.role});
    }
    return out;
  }

  void AddRoute(const std::string& method, const std::string& pattern, RouteOptions options,
                Handler handler) {
    RouteEntry r;
    r.method = method;
    std::transform(r.method.begin(), r.method.end(), r.method.begin(),
                   [](unsigned char c) { return static_cast<char>(std::toupper(c)); });
    r.pattern = pattern;
    try {
      r.re = std::regex(pattern, std::regex::ECMAScript);
    } catch (const std::regex_error& e) {
      spdlog::error("http: route {} {}: invalid pattern ({}); not registered", method, pattern,
                    e.what());
      return;
    }
    r.literal_prefix = LiteralPrefix(pattern);
    if (options.metric_name.empty()) options.metric_name = pattern;
    r.options = std::move(options);
    r.handler = std::move(handler);
    routes_.push_back(std::move(r));
  }

  void SetTokens(std::shared_ptr<const TokenStore> tokens) {
    tokens_ = tokens ? std::move(tokens) : std::make_shared<TokenStore>();
  }

  Status Bind(const std::string& host, int port) {
    if (Status s = opts_.Validate(); !s.ok()) return s;
    if (Status s = CheckBindSecurity(host, *tokens_); !s.ok()) return s;
    if (tokens_->empty()) {
      spdlog::warn(
          "http: no bearer tokens configured: serving {} WITHOUT authentication (open "
          "development mode, loopback only)",
          host);
    }
    if (port < 0 || port > 65535) {
      return Status::InvalidArgument("port " + std::to_string(port) + " is not in 0..65535",
                                     "port");
    }
    host_ = host;
    if (port == 0) {
      const int p = svr_.bind_to_any_port(host);
      if (p > 0) {
        port_ = p;
        bound_ = true;
      }
    } else if (svr_.bind_to_port(host, port)) {
      port_ = port;
      bound_ = true;
    }
    if (!bound_) {
      return Status::Unavailable(
          fmt::format("cannot listen on {}:{}: {}", host, port, edge::DiagnoseBind(host, port)));
    }
    svr_.RaiseBacklog(opts_.listen_backlog);
    spdlog::info("http: bound {}:{} ({} workers, queue {}, keep-alive {} x {} ms)", host, port_,
                 opts_.threads, opts_.max_queued, opts_.keep_alive_max_count, keep_alive_ms_);
    return Status::Ok();
  }

  Status Listen() {
    if (!bound_) return Status::FailedPrecondition("Listen() needs a successful Bind() first");
    if (stop_requested_.load()) return Status::Ok();
    const bool ok = svr_.listen_after_bind();
    spdlog::info("http: {}:{} stopped", host_, port_);
    if (!ok && !stop_requested_.load()) {
      return Status::Unavailable(
          fmt::format("the accept loop on {}:{} failed: {}", host_, port_, std::strerror(errno)));
    }
    return Status::Ok();
  }

  void Stop() {
    stop_requested_.store(true);
    StopAccepting();
  }

  // Called on the accept thread every idle interval (BoundedQueue::on_idle).
  void OnIdle() {
    if (stop_requested_.load()) StopAccepting();
  }

  bool stopping() const override { return stop_requested_.load(); }
  int port() const { return port_; }
  const std::shared_ptr<Metrics>& metrics() const { return metrics_; }
  const HttpServerOptions& options() const { return opts_; }
  const std::shared_ptr<EdgeStats>& stats() const { return stats_; }
  int read_ms() const override { return read_ms_; }
  int write_ms() const override { return write_ms_; }
  std::size_t max_header_bytes() const override { return opts_.max_header_bytes; }
  std::size_t keep_alive_max_count() const override { return opts_.keep_alive_max_count; }

  // Waits for the next request's first bytes on a kept-alive (or fresh) connection.
  bool WaitForRequest(const ConnStream& strm, int fd, bool first) const override {
    if (strm.has_buffered()) return true;
    auto budget = milliseconds(keep_alive_ms_);
    if (stopping()) {
      if (!first) return false;
      budget = std::min(budget, milliseconds(500));
    }
    const auto deadline = Clock::now() + budget;
    for (;;) {
      const auto left = std::chrono::duration_cast<milliseconds>(deadline - Clock::now());
      if (left.count() <= 0) return false;
      const int r = edge::PollFd(fd, POLLIN, std::min(50, ToMillis(left)));
      if (r > 0) return true;
      if (r < 0) return false;
      if (!first && (stopping() || stats_->queued.load() > 0)) return false;
    }
  }

  // Overflow: answer 503 on the accept thread without reading anything.
  void RejectOverloaded(int fd) override {
    metrics_
        ->GetCounter("smiled_http_connections_rejected_total",
                     "Connections answered 503 at once because the worker queue was full",
                     {{"reason", "queue_full"}})
        .Inc();
    const std::string id = NewRequestId();
    const std::string resp = edge::OverloadedResponse(id, opts_.retry_after.count());
    [[maybe_unused]] const ssize_t n =
        ::send(fd, resp.data(), resp.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
    ::shutdown(fd, SHUT_WR);
    lingerer_.Add(fd);
    spdlog::debug("http: queue full, connection answered 503 (request id {})", id);
  }

  void CloseSocket(int fd, bool linger) override {
    if (linger) {
      ::shutdown(fd, SHUT_WR);
      lingerer_.Add(fd);
    } else {
      ::shutdown(fd, SHUT_RDWR);
      ::close(fd);
    }
  }

  // Pre-routing and Expect: 100-continue: every check that must happen before the body.
  httplib::Server::HandlerResponse AdmitHook(const httplib::Request& req, httplib::Response& res);
  // The handler cpp-httplib dispatches every accepted request to.
  void Dispatch(const httplib::Request& req, httplib::Response& res);
  httplib::Server::HandlerResponse OnError(const httplib::Request& req, httplib::Response& res);
  void OnPostRouting(const httplib::Request& req, httplib::Response& res);
  void OnLog(const httplib::Request& req, const httplib::Response& res);
  void OnException(const httplib::Request& req, httplib::Response& res, std::exception_ptr ep);

 private:
  void Configure();
  void StopAccepting() {
    std::lock_guard<std::mutex> lock(stop_mu_);
    // httplib's stop() asserts on a second call while running: call it once.
    if (!svr_stop_called_ && svr_.is_running()) {
      svr_stop_called_ = true;
      svr_.stop();
    }
  }
  void Write(const HttpResponse& r, httplib::Response& res) const;

  HttpServerOptions opts_;
  std::shared_ptr<Metrics> metrics_;
  std::shared_ptr<EdgeStats> stats_;
  std::shared_ptr<const TokenStore> tokens_;
  std::vector<RouteEntry> routes_;  // written before Listen(), then read-only
  int keep_alive_ms_;
  int read_ms_;
  int write_ms_;
  std::string host_;
  int port_ = -1;
  bool bound_ = false;
  std::atomic<bool> stop_requested_{false};
  std::mutex stop_mu_;
  bool svr_stop_called_ = false;  // GUARDED_BY(stop_mu_)
  edge::Lingerer lingerer_;
  edge::EdgeServer svr_;  // last: destroyed first
};

void EdgeCore::Configure() {
  svr_.new_task_queue = [this] {
    return new edge::BoundedQueue(
        opts_.threads, opts_.max_queued, [this] { OnIdle(); }, stats_);
  };
  svr_.set_tcp_nodelay(true);
  // httplib's default sets SO_REUSEPORT, which lets a second process bind the same port
  // silently. SO_REUSEADDR only: restarts work, a taken port is an error.
  svr_.set_socket_options([](socket_t s) {
    int yes = 1;
    ::setsockopt(s, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
  });
  svr_.set_keep_alive_max_count(std::max<std::size_t>(1, opts_.keep_alive_max_count));
  svr_.set_keep_alive_timeout(std::max<time_t>(1, keep_alive_ms_ / 1000));
  svr_.set_read_timeout(read_ms_ / 1000, (read_ms_ % 1000) * 1000);
  svr_.set_write_timeout(write_ms_ / 1000, (write_ms_ % 1000) * 1000);
  const int idle = std::max(1, ToMillis(opts_.idle_interval));
  svr_.set_idle_interval(idle / 1000, (idle % 1000) * 1000);
  svr_.set_payload_max_length(opts_.max_body_bytes);

  svr_.set_pre_routing_handler(
      [this](const httplib::Request& req, httplib::Response& res) { return AdmitHook(req, res); });
  svr_.set_expect_100_continue_handler([this](const httplib::Request& req, httplib::Response& res) {
    return AdmitHook(req, res) == httplib::Server::HandlerResponse::Handled ? res.status : 100;
  });
  svr_.set_error_handler(httplib::Server::HandlerWithResponse(
      [this](const httplib::Request& req, httplib::Response& res) { return OnError(req, res); }));
  svr_.set_post_routing_handler(
      [this](const httplib::Request& req, httplib::Response& res) { OnPostRouting(req, res); });
  svr_.set_logger(
      [this](const httplib::Request& req, const httplib::Response& res) { OnLog(req, res); });
  svr_.set_exception_handler(
      [this](const httplib::Request& req, httplib::Response& res, std::exception_ptr ep) {
        OnException(req, res, std::move(ep));
      });
  auto dispatch = [this](const httplib::Request& req, httplib::Response& res) {
    Dispatch(req, res);
  };
  svr_.Get(kMatchAll, dispatch);
  svr_.Post(kMatchAll, dispatch);
  svr_.Put(kMatchAll, dispatch);
  svr_.Patch(kMatchAll, dispatch);
  svr_.Delete(kMatchAll, dispatch);
  svr_.Options(kMatchAll, dispatch);

  metrics_->GetGauge("smiled_http_workers", "HTTP worker threads")
      .Set(static_cast<double>(opts_.threads));
  auto stats = stats_;
  metrics_->SetGaugeCallback("smiled_http_queued_connections",
                             "Accepted connections waiting for a worker", {},
                             [stats] { return static_cast<double>(stats->queued.load()); });
  metrics_->SetGaugeCallback("smiled_http_busy_workers", "Workers serving a connection", {},
                             [stats] { return static_cast<double>(stats->busy.load()); });
}

void EdgeCore::Write(const HttpResponse& r, httplib::Response& res) const {
  int status = r.status;
  if (status < 100 || status > 599) {
    spdlog::error("http: handler returned invalid status {}", status);
    status = 500;
  }
  res.status = status;
  for (const auto& [name, value] : r.headers) {
    if (EqualsIgnoreCase(name, "Content-Type") || EqualsIgnoreCase(name, "Content-Length") ||
        EqualsIgnoreCase(name, "Transfer-Encoding") || EqualsIgnoreCase(name, "Connection") ||
        EqualsIgnoreCase(name, "Keep-Alive") || EqualsIgnoreCase(name, "X-Request-Id")) {
      continue;
    }
    res.set_header(name, value);  // httplib drops values with CR/LF
  }
  if (!r.body.empty() || status >= 400) {
    res.set_content(r.body, r.content_type.empty() ? "application/octet-stream" : r.content_type);
  }
  // Ranges are not served (AdmitHook): say so, or the library answers HEAD with
  // "Accept-Ranges: bytes".
  res.set_header("Accept-Ranges", "none");
  RequestState* st = CurrentRequest();
  // The library gzips a non-empty compressible body when the request accepts gzip; a 304
  // stands for the representation the same request would have got.
  const bool gzipped = st != nullptr && st->accepts_gzip && (!r.body.empty() || status == 304);
  LabelCompressed(r.content_type, gzipped, res);
  if (st != nullptr) st->edge_wrote = true;
}

httplib::Server::HandlerResponse EdgeCore::AdmitHook(const httplib::Request& req,
                                                     httplib::Response& res) {
  using HR = httplib::Server::HandlerResponse;
  thread_local RequestState fallback;
  RequestState& st = CurrentRequest() != nullptr ? *CurrentRequest() : fallback;
  if (st.admitted) return st.accepted ? HR::Unhandled : HR::Handled;
  st.admitted = true;
  st.headers_done = true;
  // The request object is ours (a local of process_request); the hooks see it as const.
  auto& mreq = const_cast<httplib::Request&>(req);
  FilterAcceptEncoding(&mreq);
  st.accepts_gzip = AcceptsGzip(req);
  StripGzipEtags(&mreq);
  // Range is not served (RFC 9110 14.2: a server may ignore it). cpp-httplib 0.11.4 parsed it
  // already and would cut the body to the range, yet keep the handler's 200: a client or a
  // cache would take the slice for the whole answer (and a POST's answer was cut too). With
  // no ranges left the full answer goes out as a 200. A Range the library cannot parse (an
  // unknown unit) is its 416 before any hook runs.
  mreq.ranges.clear();

  const std::string client_id = req.get_header_value("X-Request-Id");
  st.request_id = ValidRequestId(client_id) ? client_id : NewRequestId();

  const AdmissionLimits limits{opts_.max_path_bytes, opts_.max_header_count, opts_.max_body_bytes};
  AdmissionDecision d = Admit(HeadOf(req), routes_, *tokens_, limits);
  st.route = d.route;  // from the route match on, metrics and logs name the route
  if (!d.admitted) {
    Write(d.response, res);
    if (d.close_connection) {
      st.must_close = true;
      mreq.headers.erase("Connection");
      mreq.set_header("Connection", "close");
    }
    return HR::Handled;
  }
  st.params = std::move(d.path_params);
  st.role = d.role;
  // Without a length httplib would read a POST/PUT/PATCH/DELETE body until EOF.
  if (d.assume_empty_body) mreq.set_header("Content-Length", "0");
  st.accepted = true;
  return HR::Unhandled;
}

void EdgeCore::Dispatch(const httplib::Request& req, httplib::Response& res) {
  RequestState* st = CurrentRequest();
  if (st == nullptr || st->route == nullptr) {
    Write(Problem(404, "", "no resource at this path"), res);
    return;
  }
  HttpRequest hr;
  hr.method = req.method;
  hr.path = req.path;
  for (const auto& [k, v] : req.params) hr.query.emplace(k, v);
  if (auto q = req.target.find('?'); q != std::string::npos)
    hr.query_text = req.target.substr(q + 1);
  for (const auto& [k, v] : req.headers) {
    if (IsInjectedHeader(k)) continue;
    std::string key = k;
    std::transform(key.begin(), key.end(), key.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    hr.headers.emplace(std::move(key), v);
  }
  hr.body = std::move(const_cast<httplib::Request&>(req).body);
  hr.path_params = st->params;
  hr.remote_addr = req.remote_addr;
  hr.request_id = st->request_id;
  hr.role = st->role;

  HttpResponse out;
  try {
    out = st->route->handler(hr);
  } catch (const std::exception& e) {
    spdlog::error("http: request {}: handler {} {} threw: {}", st->request_id, req.method,
                  st->route->options.metric_name, e.what());
    out = Problem(500, "", "the server could not complete the request");
  } catch (...) {
    spdlog::error("http: request {}: handler {} {} threw a non-exception", st->request_id,
                  req.method, st->route->options.metric_name);
    out = Problem(500, "", "the server could not complete the request");
  }
  Write(out, res);
}

httplib::Server::HandlerResponse EdgeCore::OnError(const httplib::Request& req,
                                                   httplib::Response& res) {
  using HR = httplib::Server::HandlerResponse;
  RequestState* st = CurrentRequest();
  if (st != nullptr && st->abort != RequestState::Abort::kNone) {
    res.status = st->abort == RequestState::Abort::kHeaderTimeout ? 408 : 431;
    res.body.clear();
    st->edge_wrote = false;
  }
  if (st != nullptr && st->edge_wrote) return HR::Unhandled;  // our answer: leave it
  if (!res.body.empty()) return HR::Unhandled;
  // A library-generated error (unparsable request, 413 payload, 414 URI, 416 range...).
  std::string detail;
  switch (res.status) {
    case 400:
      detail = "the request could not be parsed";
      break;
    case 408:
      detail = "the request headers did not arrive in time";
      break;
    case 413:
      detail = "the request body is too large";
      break;
    case 414:
      detail = "the request target is longer than 8192 bytes";
      break;
    case 416:
      detail = "the Range header is not satisfiable";
      break;
    case 431:
      detail = fmt::format("the request line and headers exceed {} bytes", opts_.max_header_bytes);
      break;
    default:
      break;
  }
  res.headers.erase("EXCEPTION_WHAT");
  res.set_content(ProblemBody(res.status, ReasonPhrase(res.status), detail),
                  std::string(kProblemContentType));
  if (st != nullptr) {
    st->must_close = true;  // the framing of what follows is unknown
    st->edge_wrote = true;
  }
  auto& mreq = const_cast<httplib::Request&>(req);
  mreq.headers.erase("Connection");
  mreq.set_header("Connection", "close");
  return HR::Handled;
}

void EdgeCore::OnPostRouting(const httplib::Request& req, httplib::Response& res) {
  RequestState* st = CurrentRequest();
  std::string id;
  if (st != nullptr && !st->request_id.empty()) {
    id = st->request_id;
  } else {
    const std::string client_id = req.get_header_value("X-Request-Id");
    id = ValidRequestId(client_id) ? client_id : NewRequestId();
    if (st != nullptr) st->request_id = id;
  }
  res.headers.erase("X-Request-Id");
  res.headers.erase("EXCEPTION_WHAT");
  res.set_header("X-Request-Id", id);
  if (!res.has_header("X-Content-Type-Options"))
    res.set_header("X-Content-Type-Options", "nosniff");
  if (stopping() || (st != nullptr && st->must_close)) {
    res.headers.erase("Keep-Alive");
    res.headers.erase("Connection");
    res.set_header("Connection", "close");
  }
}

void EdgeCore::OnLog(const httplib::Request& req, const httplib::Response& res) {
  const RequestState* st = CurrentRequest();
  AccessRecord r;
  r.method = req.method;
  r.path = req.path;
  r.route = st != nullptr && st->route != nullptr ? st->route->options.metric_name
                                                  : std::string(kUnmatchedRoute);
  r.status = res.status;
  if (st != nullptr) {
    r.seconds = std::chrono::duration<double>(Clock::now() - st->start).count();
    r.request_id = st->request_id;
  }
  r.bytes = res.body.size();
  // httplib sets req.remote_addr only once the head parsed; the socket always knows.
  r.remote_addr = !req.remote_addr.empty() || st == nullptr ? req.remote_addr : st->remote_addr;
  RecordRequestMetrics(*metrics_, r);
  if (opts_.access_log) WriteAccessLog(r);
}

void EdgeCore::OnException(const httplib::Request& req, httplib::Response& res,
                           std::exception_ptr ep) {
  std::string what = "unknown exception";
  try {
    if (ep) std::rethrow_exception(ep);
  } catch (const std::exception& e) {
    what = e.what();
  } catch (...) {
  }
  const std::string id = CurrentRequest() != nullptr ? CurrentRequest()->request_id : std::string();
  spdlog::error("http: request {} {} {}: exception escaped: {}", id, req.method,
                EscapeForLog(req.path), what);
  res = httplib::Response();
  res.version = "HTTP/1.1";
  Write(Problem(500, "", "the server could not complete the request"), res);
  if (CurrentRequest() != nullptr) CurrentRequest()->must_close = true;
}

}  // namespace

// ---------------------------------------------------------------------------------------
Status HttpServerOptions::Validate() const {
  if (threads < 1) return Status::InvalidArgument("threads must be at least 1", "threads");
  if (threads > 4096) return Status::InvalidArgument("threads must be at most 4096", "threads");
  if (keep_alive_max_count < 1) {
    return Status::InvalidArgument("keep_alive_max_count must be at least 1",
                                   "keep_alive_max_count");
  }
  const auto ra = Effective(read_timeout_ms, read_timeout);
  const auto wa = Effective(write_timeout_ms, write_timeout);
  if (ra.count() <= 0) return Status::InvalidArgument("read timeout must be > 0", "read_timeout");
  if (wa.count() <= 0) {
    return Status::InvalidArgument("write timeout must be > 0", "write_timeout");
  }
  if (max_header_bytes < 1024) {
    return Status::InvalidArgument("max_header_bytes must be at least 1024", "max_header_bytes");
  }
  if (max_path_bytes < 1) return Status::InvalidArgument("max_path_bytes must be > 0");
  return Status::Ok();
}

struct HttpServer::Impl : EdgeCore {
  using EdgeCore::EdgeCore;
};

HttpServer::HttpServer(HttpServerOptions options, std::shared_ptr<Metrics> metrics)
    : impl_(std::make_unique<Impl>(std::move(options), std::move(metrics))) {}

HttpServer::~HttpServer() { impl_->Stop(); }

void HttpServer::Route(const std::string& method, const std::string& pattern, RouteOptions options,
                       Handler handler) {
  impl_->AddRoute(method, pattern, std::move(options), std::move(handler));
}

std::vector<RouteInfo> HttpServer::Routes() const { return impl_->Routes(); }

void HttpServer::ServeMetrics(const std::string& path, Role role) {
  std::weak_ptr<Metrics> weak = impl_->metrics();
  Route("GET", path, RoleRoute(role, path), [weak](const HttpRequest&) {
    if (auto m = weak.lock()) return MetricsResponse(*m);
    return Problem(503, "", "metrics are not available");
  });
}

void HttpServer::SetTokens(std::shared_ptr<const TokenStore> tokens) {
  impl_->SetTokens(std::move(tokens));
}

Status HttpServer::Bind(const std::string& host, int port) { return impl_->Bind(host, port); }
int HttpServer::port() const { return impl_->port(); }
Status HttpServer::Listen() { return impl_->Listen(); }
void HttpServer::Stop() { impl_->Stop(); }
const std::shared_ptr<Metrics>& HttpServer::metrics() const { return impl_->metrics(); }

}  // namespace smiled::server
