// server/http/http_server.cpp — the HTTP edge on cpp-httplib 0.11.4 (see http_server.h).
// The only translation unit that includes <httplib.h>.
//
// How it sits on the library (0.11.4 semantics, checked against its source):
//  - Server::listen_internal() accepts, then hands `[=]{ process_and_close_socket(sock); }`
//    to TaskQueue::enqueue(). We install a BoundedQueue through new_task_queue and
//    override the (virtual) process_and_close_socket() in EdgeServer, so that
//      * a connection that finds the queue full is answered by the accept thread itself
//        with a canned 503 (enqueue runs the task with a thread-local "reject" flag);
//      * our own connection loop drives the protected Server::process_request() with our
//        own Stream: a total deadline and byte cap for request line + headers (the library
//        only has a per-read timeout and an 8192-byte per-line limit, with no count or
//        total limit), keep-alive that yields idle connections to waiting ones, and a
//        forced close (with lingering drain) after we reject a request whose body was not
//        read;
//  - process_request() parses the request line and headers, calls the Expect: 100-continue
//    handler, then routing(): the pre-routing handler runs BEFORE the body is read, so all
//    admission checks (route, auth, framing, caps) live in Admit(), called from both;
//  - write_response_core() calls the error handler for every status >= 400 (also ours:
//    it must leave bodies alone), then the post-routing handler, writes, then the logger.
#include "server/http/http_server.h"

#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <pthread.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <mutex>
#include <random>
#include <regex>
#include <set>
#include <thread>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <httplib.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "server/http/auth.h"
#include "server/http/logging.h"
#include "server/http/metrics.h"
#include "server/http/problem.h"

namespace smiled::server {
namespace {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

constexpr std::size_t kRecvBufferBytes = 16 << 10;
constexpr std::size_t kLingerMaxSockets = 512;
constexpr std::size_t kLingerMaxBytes = 1 << 20;
constexpr const char* kMatchAll = "[\\s\\S]*";
// Headers cpp-httplib adds to every request (a client may send them too: never trusted).
constexpr std::string_view kInjectedHeaders[] = {"REMOTE_ADDR", "REMOTE_PORT", "LOCAL_ADDR",
                                                 "LOCAL_PORT"};

int ToMillis(milliseconds ms) {
  return static_cast<int>(std::clamp<long long>(ms.count(), 0, 24LL * 3600 * 1000));
}

milliseconds Effective(milliseconds fine, std::chrono::seconds coarse) {
  return fine.count() > 0 ? fine : std::chrono::duration_cast<milliseconds>(coarse);
}

// poll() one fd; >0 ready (or hang-up/error), 0 timeout, <0 error.
int PollFd(int fd, short events, int timeout_ms) {
  pollfd p{fd, events, 0};
  for (;;) {
    const int r = ::poll(&p, 1, timeout_ms);
    if (r < 0 && errno == EINTR) continue;
    return r;
  }
}

// application/x-www-form-urlencoded or multipart/form-data, with or without parameters.
bool IsFormMediaType(std::string_view content_type) {
  std::string_view media = content_type.substr(0, content_type.find(';'));
  while (!media.empty() && (media.back() == ' ' || media.back() == '\t')) media.remove_suffix(1);
  while (!media.empty() && (media.front() == ' ' || media.front() == '\t')) media.remove_prefix(1);
  return EqualsIgnoreCase(media, "application/x-www-form-urlencoded") ||
         EqualsIgnoreCase(media, "multipart/form-data");
}

bool IsInjectedHeader(std::string_view name) {
  for (auto h : kInjectedHeaders) {
    if (EqualsIgnoreCase(name, h)) return true;
  }
  return false;
}

std::string NewRequestId() {
  thread_local std::mt19937_64 rng{[] {
    std::random_device rd;
    std::seed_seq seq{rd(), rd(), rd(), rd()};
    return std::mt19937_64(seq);
  }()};
  return fmt::format("{:016x}{:016x}", rng(), rng());
}

bool ValidRequestId(std::string_view id) {
  if (id.empty() || id.size() > 128) return false;
  for (char c : id) {
    const auto u = static_cast<unsigned char>(c);
    if (!(std::isalnum(u) || c == '-' || c == '_' || c == '.' || c == ':')) return false;
  }
  return true;
}

bool ValidUtf8(std::string_view s) {
  std::size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    std::size_t n = 0;
    unsigned cp = 0;
    if (c < 0x80) {
      ++i;
      continue;
    } else if ((c & 0xE0) == 0xC0) {
      n = 1;
      cp = c & 0x1FU;
    } else if ((c & 0xF0) == 0xE0) {
      n = 2;
      cp = c & 0x0FU;
    } else if ((c & 0xF8) == 0xF0) {
      n = 3;
      cp = c & 0x07U;
    } else {
      return false;
    }
    if (i + n >= s.size()) return false;
    for (std::size_t k = 1; k <= n; ++k) {
      const auto cc = static_cast<unsigned char>(s[i + k]);
      if ((cc & 0xC0) != 0x80) return false;
      cp = (cp << 6) | (cc & 0x3FU);
    }
    if ((n == 1 && cp < 0x80) || (n == 2 && cp < 0x800) || (n == 3 && cp < 0x10000) ||
        cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) {
      return false;
    }
    i += n + 1;
  }
  return true;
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

// Text-log safe: control characters and quotes escaped.
std::string EscapeForLog(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  for (char c : s) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x20 || u == 0x7f || c == '"' || c == '\\') {
      out += fmt::format("\\x{:02x}", u);
    } else {
      out += c;
    }
  }
  return out;
}

bool ExpectsContent(std::string_view method) {
  return method == "POST" || method == "PUT" || method == "PATCH" || method == "DELETE" ||
         method == "PRI";
}

// ---------------------------------------------------------------------------------------
// Per-request state, shared by the hooks cpp-httplib calls on the worker thread.
struct RequestState {
  Clock::time_point start = Clock::now();
  Clock::time_point header_deadline = Clock::time_point::max();
  std::size_t header_bytes = 0;
  bool headers_done = false;
  enum class Abort { kNone, kHeaderTimeout, kHeaderTooLarge } abort = Abort::kNone;
  bool admitted = false;    // Admit() ran
  bool accepted = false;    // ... and let the request through
  bool edge_wrote = false;  // the response came from us (not a library default)
  bool must_close = false;  // close (with lingering drain) after this response
  std::string request_id;
  const struct RouteEntry* route = nullptr;
  std::vector<std::string> params;
  Role role = Role::kNone;
};

thread_local RequestState* t_state = nullptr;  // the request this worker is serving
thread_local bool t_reject = false;            // BoundedQueue is running an overflow task

struct RouteEntry {
  std::string method;
  std::string pattern;
  std::regex re;
  RouteOptions options;
  Handler handler;
};

// Shared counters (kept alive by gauge callbacks that may outlive the server).
struct EdgeStats {
  std::atomic<std::size_t> queued{0};
  std::atomic<std::size_t> busy{0};
  std::atomic<std::size_t> lingering{0};
};

// ---------------------------------------------------------------------------------------
// The socket stream cpp-httplib's process_request() reads and writes through.
class ConnStream final : public httplib::Stream {
 public:
  ConnStream(int fd, int read_timeout_ms, int write_timeout_ms, std::size_t max_header_bytes,
             RequestState* state)
      : fd_(fd),
        read_timeout_ms_(read_timeout_ms),
        write_timeout_ms_(write_timeout_ms),
        max_header_bytes_(max_header_bytes),
        state_(state) {
    sockaddr_storage addr{};
    socklen_t len = sizeof(addr);
    if (::getpeername(fd, reinterpret_cast<sockaddr*>(&addr), &len) == 0) {
      Describe(addr, len, remote_ip_, remote_port_);
    }
    len = sizeof(addr);
    if (::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) == 0) {
      Describe(addr, len, local_ip_, local_port_);
    }
  }

  bool is_readable() const override {
    return pos_ < len_ || PollFd(fd_, POLLIN, read_timeout_ms_) > 0;
  }
  bool is_writable() const override { return PollFd(fd_, POLLOUT, write_timeout_ms_) > 0; }

  ssize_t read(char* ptr, size_t size) override {
    RequestState& st = *state_;
    if (pos_ >= len_) {
      for (;;) {
        int timeout = read_timeout_ms_;
        if (!st.headers_done) {
          const auto left =
              std::chrono::duration_cast<milliseconds>(st.header_deadline - Clock::now());
          if (left.count() <= 0) {
            st.abort = RequestState::Abort::kHeaderTimeout;
            return -1;
          }
          timeout = std::min(timeout, ToMillis(left));
        }
        const int pr = PollFd(fd_, POLLIN, timeout);
        if (pr == 0) {
          if (!st.headers_done) st.abort = RequestState::Abort::kHeaderTimeout;
          return -1;
        }
        if (pr < 0) return -1;
        const ssize_t n = ::recv(fd_, buf_, sizeof(buf_), 0);
        if (n < 0 && (errno == EINTR || errno == EAGAIN)) continue;
        if (n <= 0) return n;
        pos_ = 0;
        len_ = static_cast<std::size_t>(n);
        break;
      }
    }
    const std::size_t n = std::min(size, len_ - pos_);
    if (!st.headers_done) {
      st.header_bytes += n;
      if (st.header_bytes > max_header_bytes_) {
        st.abort = RequestState::Abort::kHeaderTooLarge;
        return -1;
      }
    }
    std::memcpy(ptr, buf_ + pos_, n);
    pos_ += n;
    return static_cast<ssize_t>(n);
  }

  ssize_t write(const char* ptr, size_t size) override {
    std::size_t off = 0;
    while (off < size) {
      if (PollFd(fd_, POLLOUT, write_timeout_ms_) <= 0) return -1;
      const ssize_t n = ::send(fd_, ptr + off, size - off, MSG_NOSIGNAL);
      if (n < 0) {
        if (errno == EINTR || errno == EAGAIN) continue;
        return -1;
      }
      off += static_cast<std::size_t>(n);
    }
    return static_cast<ssize_t>(size);
  }

  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    ip = remote_ip_;
    port = remote_port_;
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    ip = local_ip_;
    port = local_port_;
  }
  socket_t socket() const override { return fd_; }

  bool has_buffered() const { return pos_ < len_; }

 private:
  static void Describe(const sockaddr_storage& addr, socklen_t len, std::string& ip, int& port) {
    char host[NI_MAXHOST];
    char serv[NI_MAXSERV];
    if (::getnameinfo(reinterpret_cast<const sockaddr*>(&addr), len, host, sizeof(host), serv,
                      sizeof(serv), NI_NUMERICHOST | NI_NUMERICSERV) == 0) {
      ip = host;
      port = std::atoi(serv);
    }
  }

  int fd_;
  int read_timeout_ms_;
  int write_timeout_ms_;
  std::size_t max_header_bytes_;
  RequestState* state_;
  char buf_[kRecvBufferBytes];
  std::size_t pos_ = 0;
  std::size_t len_ = 0;
  std::string remote_ip_;
  int remote_port_ = -1;
  std::string local_ip_;
  int local_port_ = -1;
};

// ---------------------------------------------------------------------------------------
// Closes sockets we rejected without reading their input: shut down our side, then read
// and discard what the client still sends (bounded in time and bytes) before close(), so
// the client sees our answer rather than a TCP reset (Apache's "lingering close").
class Lingerer {
 public:
  Lingerer(milliseconds linger, std::shared_ptr<EdgeStats> stats)
      : linger_(linger), stats_(std::move(stats)), thread_([this] { Run(); }) {}
  ~Lingerer() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    thread_.join();
    for (auto& it : pending_) ::close(it.fd);
  }
  Lingerer(const Lingerer&) = delete;
  Lingerer& operator=(const Lingerer&) = delete;

  // Takes ownership of `fd` (already shut down for writing).
  void Add(int fd) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (!stop_ && pending_.size() + active_ < kLingerMaxSockets) {
        pending_.push_back({fd, Clock::now() + linger_, 0});
        stats_->lingering.fetch_add(1);
        cv_.notify_one();
        return;
      }
    }
    ::close(fd);
  }

 private:
  struct Item {
    int fd;
    Clock::time_point deadline;
    std::size_t drained;
  };

  void Run() {
    std::vector<Item> items;
    std::vector<pollfd> fds;
    char sink[4096];
    for (;;) {
      {
        std::unique_lock<std::mutex> lock(mu_);
        if (items.empty()) cv_.wait(lock, [&] { return stop_ || !pending_.empty(); });
        for (auto& it : pending_) items.push_back(it);
        pending_.clear();
        active_ = items.size();
        if (stop_) break;
      }
      fds.clear();
      for (const auto& it : items) fds.push_back({it.fd, POLLIN, 0});
      const int r = ::poll(fds.data(), static_cast<nfds_t>(fds.size()), 50);
      const auto now = Clock::now();
      std::vector<Item> keep;
      for (std::size_t i = 0; i < items.size(); ++i) {
        bool done = now >= items[i].deadline;
        if (!done && r > 0 && fds[i].revents != 0) {
          for (;;) {
            const ssize_t n = ::recv(items[i].fd, sink, sizeof(sink), MSG_DONTWAIT);
            if (n > 0) {
              items[i].drained += static_cast<std::size_t>(n);
              if (items[i].drained > kLingerMaxBytes) {
                done = true;
                break;
              }
              continue;
            }
            if (n < 0 && (errno == EAGAIN || errno == EINTR)) break;
            done = true;  // EOF or error
            break;
          }
        }
        if (done) {
          ::close(items[i].fd);
          stats_->lingering.fetch_sub(1);
        } else {
          keep.push_back(items[i]);
        }
      }
      items.swap(keep);
    }
    for (auto& it : items) {
      ::close(it.fd);
      stats_->lingering.fetch_sub(1);
    }
  }

  milliseconds linger_;
  std::shared_ptr<EdgeStats> stats_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<Item> pending_;  // GUARDED_BY(mu_)
  std::size_t active_ = 0;     // GUARDED_BY(mu_)
  bool stop_ = false;          // GUARDED_BY(mu_)
  std::thread thread_;
};

class EdgeCore;

// ---------------------------------------------------------------------------------------
// The worker pool: `threads` workers, at most `max_queued` connections waiting. When full,
// enqueue() runs the task at once with t_reject set: EdgeServer then writes a 503.
class BoundedQueue final : public httplib::TaskQueue {
 public:
  BoundedQueue(std::size_t threads, std::size_t max_queued, EdgeCore* core,
               std::shared_ptr<EdgeStats> stats);
  ~BoundedQueue() override = default;
  void enqueue(std::function<void()> fn) override;
  void shutdown() override;
  void on_idle() override;

 private:
  void Work();

  std::size_t max_queued_;
  EdgeCore* core_;
  std::shared_ptr<EdgeStats> stats_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> jobs_;  // GUARDED_BY(mu_)
  bool shutdown_ = false;                   // GUARDED_BY(mu_)
  std::vector<std::thread> threads_;
};

// ---------------------------------------------------------------------------------------
class EdgeServer final : public httplib::Server {
 public:
  explicit EdgeServer(EdgeCore* core) : core_(core) {}

  // The library listens with a compiled-in backlog of 5 (CPPHTTPLIB_LISTEN_BACKLOG); on
  // Linux listen() again on the bound socket raises it.
  void RaiseBacklog(int backlog) {
    const socket_t s = svr_sock_;
    if (s != INVALID_SOCKET && backlog > 5) ::listen(s, backlog);
  }

 private:
  // cpp-httplib's per-connection entry point (a private virtual: overriding is allowed).
  bool process_and_close_socket(socket_t sock) override;
  EdgeCore* core_;
};

// Everything the edge knows; HttpServer::Impl is this.
class EdgeCore {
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
          fmt::format("cannot listen on {}:{}: {}", host, port, DiagnoseBind(host, port)));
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

  bool stopping() const { return stop_requested_.load(); }
  int port() const { return port_; }
  const std::shared_ptr<Metrics>& metrics() const { return metrics_; }
  const HttpServerOptions& options() const { return opts_; }
  const std::shared_ptr<EdgeStats>& stats() const { return stats_; }
  int read_ms() const { return read_ms_; }
  int write_ms() const { return write_ms_; }

  // Waits for the next request's first bytes on a kept-alive (or fresh) connection.
  bool WaitForRequest(const ConnStream& strm, int fd, bool first) const {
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
      const int r = PollFd(fd, POLLIN, std::min(50, ToMillis(left)));
      if (r > 0) return true;
      if (r < 0) return false;
      if (!first && (stopping() || stats_->queued.load() > 0)) return false;
    }
  }

  // Overflow: answer 503 on the accept thread without reading anything.
  void RejectOverloaded(int fd) {
    metrics_
        ->GetCounter("smiled_http_connections_rejected_total",
                     "Connections answered 503 at once because the worker queue was full",
                     {{"reason", "queue_full"}})
        .Inc();
    const std::string id = NewRequestId();
    const auto retry = opts_.retry_after.count();
    const std::string body = ProblemBody(
        503, "Service Unavailable", fmt::format("the server is at capacity; retry in {} s", retry));
    const std::string resp = fmt::format(
        "HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/problem+json\r\n"
        "Content-Length: {}\r\nRetry-After: {}\r\nX-Request-Id: {}\r\n"
        "X-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\n{}",
        body.size(), retry, id, body);
    [[maybe_unused]] const ssize_t n =
        ::send(fd, resp.data(), resp.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
    ::shutdown(fd, SHUT_WR);
    lingerer_.Add(fd);
    spdlog::debug("http: queue full, connection answered 503 (request id {})", id);
  }

  void CloseSocket(int fd, bool linger) {
    if (linger) {
      ::shutdown(fd, SHUT_WR);
      lingerer_.Add(fd);
    } else {
      ::shutdown(fd, SHUT_RDWR);
      ::close(fd);
    }
  }

  // Pre-routing and Expect: 100-continue: every check that must happen before the body.
  httplib::Server::HandlerResponse Admit(const httplib::Request& req, httplib::Response& res);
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
  static std::string DiagnoseBind(const std::string& host, int port);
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
  Lingerer lingerer_;
  EdgeServer svr_;  // last: destroyed first
};

// ---------------------------------------------------------------------------------------
BoundedQueue::BoundedQueue(std::size_t threads, std::size_t max_queued, EdgeCore* core,
                           std::shared_ptr<EdgeStats> stats)
    : max_queued_(max_queued), core_(core), stats_(std::move(stats)) {
  threads_.reserve(threads);
  for (std::size_t i = 0; i < threads; ++i) {
    threads_.emplace_back([this, i] {
      const std::string name = fmt::format("smiled-http-{}", i);
      pthread_setname_np(pthread_self(), name.substr(0, 15).c_str());
      Work();
    });
  }
}

void BoundedQueue::enqueue(std::function<void()> fn) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (!shutdown_ && jobs_.size() < max_queued_) {
      jobs_.push_back(std::move(fn));
      stats_->queued.store(jobs_.size());
      cv_.notify_one();
      return;
    }
  }
  // Full: run the connection task here, in "reject" mode (a canned 503, no reading).
  t_reject = true;
  try {
    fn();
  } catch (...) {
  }
  t_reject = false;
}

void BoundedQueue::shutdown() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    shutdown_ = true;
  }
  cv_.notify_all();
  for (auto& t : threads_) t.join();
  threads_.clear();
}

void BoundedQueue::on_idle() { core_->OnIdle(); }

void BoundedQueue::Work() {
  for (;;) {
    std::function<void()> fn;
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait(lock, [&] { return shutdown_ || !jobs_.empty(); });
      if (jobs_.empty()) return;  // shutdown and drained
      fn = std::move(jobs_.front());
      jobs_.pop_front();
      stats_->queued.store(jobs_.size());
    }
    stats_->busy.fetch_add(1);
    try {
      fn();
    } catch (const std::exception& e) {
      spdlog::error("http: connection task failed: {}", e.what());
    } catch (...) {
      spdlog::error("http: connection task failed");
    }
    stats_->busy.fetch_sub(1);
  }
}

// ---------------------------------------------------------------------------------------
bool EdgeServer::process_and_close_socket(socket_t sock) {
  if (t_reject) {
    core_->RejectOverloaded(sock);
    return true;
  }
  int yes = 1;
  ::setsockopt(sock, IPPROTO_TCP, TCP_NODELAY, &yes, sizeof(yes));
  RequestState st;
  ConnStream strm(sock, core_->read_ms(), core_->write_ms(), core_->options().max_header_bytes,
                  &st);
  t_state = &st;
  bool ret = false;
  bool linger = false;
  try {
    std::size_t remaining = core_->options().keep_alive_max_count;
    bool first = true;
    while (remaining > 0) {
      if (!core_->WaitForRequest(strm, sock, first)) break;
      st = RequestState{};
      st.start = Clock::now();
      st.header_deadline = st.start + milliseconds(core_->read_ms());
      const bool close_connection = remaining == 1 || core_->stopping();
      bool connection_closed = false;
      ret = process_request(strm, close_connection, connection_closed, nullptr);
      if (st.must_close || st.abort != RequestState::Abort::kNone) {
        linger = true;
        break;
      }
      if (!ret || connection_closed || close_connection) break;
      --remaining;
      first = false;
    }
  } catch (const std::exception& e) {
    spdlog::error("http: connection failed: {}", e.what());
    linger = true;
  } catch (...) {
    spdlog::error("http: connection failed");
    linger = true;
  }
  t_state = nullptr;
  core_->CloseSocket(sock, linger);
  return ret;
}

// ---------------------------------------------------------------------------------------
void EdgeCore::Configure() {
  svr_.new_task_queue = [this] {
    return new BoundedQueue(opts_.threads, opts_.max_queued, this, stats_);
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
      [this](const httplib::Request& req, httplib::Response& res) { return Admit(req, res); });
  svr_.set_expect_100_continue_handler([this](const httplib::Request& req, httplib::Response& res) {
    return Admit(req, res) == httplib::Server::HandlerResponse::Handled ? res.status : 100;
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

std::string EdgeCore::DiagnoseBind(const std::string& host, int port) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE;
  addrinfo* res = nullptr;
  const std::string service = std::to_string(port);
  const int rc = ::getaddrinfo(host.c_str(), service.c_str(), &hints, &res);
  if (rc != 0) return std::string("cannot resolve the host (") + ::gai_strerror(rc) + ")";
  std::string reason = "unknown error";
  for (addrinfo* p = res; p != nullptr; p = p->ai_next) {
    const int fd = ::socket(p->ai_family, p->ai_socktype | SOCK_CLOEXEC, p->ai_protocol);
    if (fd < 0) {
      reason = std::strerror(errno);
      continue;
    }
    int yes = 1;
    ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
    if (::bind(fd, p->ai_addr, p->ai_addrlen) != 0) {
      const int err = errno;
      reason = std::strerror(err);
      if (err == EADDRINUSE) reason += " (the port is taken by another process)";
      if (err == EACCES) reason += " (ports below 1024 need privileges)";
      if (err == EADDRNOTAVAIL) reason += " (no local interface has this address)";
      ::close(fd);
      continue;
    }
    if (::listen(fd, 1) != 0) {
      reason = std::strerror(errno);
      ::close(fd);
      continue;
    }
    ::close(fd);
    reason = "transient failure (a retry succeeded)";
    break;
  }
  ::freeaddrinfo(res);
  return reason;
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
  if (t_state != nullptr) t_state->edge_wrote = true;
}

httplib::Server::HandlerResponse EdgeCore::Admit(const httplib::Request& req,
                                                 httplib::Response& res) {
  using HR = httplib::Server::HandlerResponse;
  thread_local RequestState fallback;
  RequestState& st = t_state != nullptr ? *t_state : fallback;
  if (st.admitted) return st.accepted ? HR::Unhandled : HR::Handled;
  st.admitted = true;
  st.headers_done = true;
  // The request object is ours (a local of process_request); the hooks see it as const.
  auto& mreq = const_cast<httplib::Request&>(req);

  const std::string client_id = req.get_header_value("X-Request-Id");
  st.request_id = ValidRequestId(client_id) ? client_id : NewRequestId();

  // Framing facts first: they decide whether a rejection must close the connection.
  const bool has_te = req.has_header("Transfer-Encoding");
  const std::size_t cl_count = req.get_header_value_count("Content-Length");
  bool cl_valid = true;
  std::uint64_t content_length = 0;
  if (cl_count == 1) {
    const std::string v = req.get_header_value("Content-Length");
    cl_valid = !v.empty() && v.size() <= 18 &&
               std::all_of(v.begin(), v.end(), [](char c) { return c >= '0' && c <= '9'; });
    if (cl_valid) content_length = std::stoull(v);
  } else if (cl_count > 1) {
    cl_valid = false;
  }
  const bool body_pending = has_te || !cl_valid || content_length > 0;

  auto reject = [&](HttpResponse r) {
    Write(r, res);
    if (body_pending || r.status == 411) {
      st.must_close = true;
      mreq.headers.erase("Connection");
      mreq.set_header("Connection", "close");
    }
    return HR::Handled;
  };

  // 1. The path (already percent-decoded by httplib).
  const std::string& path = req.path;
  if (path.size() > opts_.max_path_bytes) {
    return reject(
        Problem(414, "", fmt::format("the path is longer than {} bytes", opts_.max_path_bytes)));
  }
  if (path.empty() || path.front() != '/') {
    return reject(Problem(400, "", "the request target must be an absolute path"));
  }
  for (char c : path) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x20 || u == 0x7f) {
      return reject(Problem(400, "", "the path contains control characters"));
    }
  }
  if (!ValidUtf8(path)) return reject(Problem(400, "", "the path is not valid UTF-8"));
  if (HasDotSegment(path)) {
    return reject(Problem(400, "", "the path contains '.' or '..' segments"));
  }

  // 2. Header count (httplib itself has no limit; line length is capped at 8192).
  std::size_t header_count = 0;
  for (const auto& h : req.headers) {
    if (!IsInjectedHeader(h.first)) ++header_count;
  }
  if (header_count > opts_.max_header_count) {
    return reject(
        Problem(431, "", fmt::format("more than {} header fields", opts_.max_header_count)));
  }

  // 3. The route.
  const RouteEntry* route = nullptr;
  std::smatch m;
  std::set<std::string> allowed;
  for (const auto& r : routes_) {
    if (!std::regex_match(path, m, r.re)) continue;
    if (r.method == req.method || (req.method == "HEAD" && r.method == "GET")) {
      route = &r;
      break;
    }
    allowed.insert(r.method);
  }
  if (route == nullptr) {
    if (allowed.empty()) {
      return reject(Problem(404, "", "no resource at this path"));
    }
    if (allowed.count("GET") != 0) allowed.insert("HEAD");
    allowed.insert("OPTIONS");
    std::string allow;
    for (const char* meth : {"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"}) {
      if (allowed.count(meth) != 0) allow += (allow.empty() ? "" : ", ") + std::string(meth);
    }
    if (req.method == "OPTIONS") {
      HttpResponse r;
      r.status = 204;
      r.headers.emplace_back("Allow", allow);
      return reject(std::move(r));
    }
    HttpResponse r = Problem(405, "", "method " + req.method + " is not allowed here");
    r.headers.emplace_back("Allow", allow);
    return reject(std::move(r));
  }
  st.params.assign(m.size() > 1 ? m.size() - 1 : 0, std::string());
  for (std::size_t i = 1; i < m.size(); ++i) st.params[i - 1] = m[i].str();

  // 4. Authentication.
  std::optional<std::string> authz;
  if (req.has_header("Authorization")) {
    authz = req.get_header_value_count("Authorization") == 1 ? req.get_header_value("Authorization")
                                                             : std::string();
  }
  const AuthDecision auth = Authorize(*tokens_, authz, route->options.role);
  st.route = route;  // from here on, metrics and logs name the route
  if (auth.outcome != AuthOutcome::kOk) {
    HttpResponse r;
    if (auth.outcome == AuthOutcome::kForbidden) {
      r = Problem(403, "",
                  fmt::format("this route needs the {} role", RoleName(route->options.role)));
    } else {
      r = Problem(401, "",
                  auth.outcome == AuthOutcome::kMissing
                      ? "a bearer token is required (Authorization: Bearer <token>)"
                      : "the bearer token is not valid");
    }
    r.headers.emplace_back("WWW-Authenticate", WwwAuthenticate(auth.outcome));
    return reject(std::move(r));
  }
  st.role = auth.role;

  // 5. Framing and body caps, decided from the headers: the body is not read yet.
  const bool takes_body = route->options.max_body_bytes > 0 && ExpectsContent(req.method);
  const std::size_t cap = std::min(route->options.max_body_bytes, opts_.max_body_bytes);
  if (has_te) {
    if (takes_body) {
      return reject(Problem(411, "",
                            "Transfer-Encoding (chunked) request bodies are not accepted; "
                            "send the body with a Content-Length"));
    }
    return reject(Problem(413, "", "this route takes no request body"));
  }
  if (!cl_valid) {
    return reject(Problem(400, "", "Content-Length must be one decimal number"));
  }
  if (req.has_header("Content-Encoding")) {
    HttpResponse r = Problem(415, "",
                             "request bodies must not be compressed (Content-Encoding is not "
                             "accepted)");
    r.headers.emplace_back("Accept-Encoding", "identity");
    return reject(std::move(r));
  }
  if (takes_body) {
    if (cl_count == 0) {
      return reject(Problem(411, "", "this route needs a Content-Length header"));
    }
    if (content_length > cap) {
      return reject(Problem(
          413, "",
          fmt::format("the body is {} bytes; this route accepts at most {}", content_length, cap)));
    }
    // httplib would parse a form body into the query parameters; no route of ours takes one.
    if (content_length > 0 && req.has_header("Content-Type") &&
        IsFormMediaType(req.get_header_value("Content-Type"))) {
      return reject(Problem(415, "",
                            "form bodies are not accepted; send application/json (or, for "
                            "POST /v1/rigs, model/gltf-binary)"));
    }
  } else {
    if (content_length > 0) return reject(Problem(413, "", "this route takes no request body"));
    // Without a length httplib would read a POST/PUT/PATCH/DELETE body until EOF.
    if (cl_count == 0 && ExpectsContent(req.method)) mreq.set_header("Content-Length", "0");
  }

  st.accepted = true;
  return HR::Unhandled;
}

void EdgeCore::Dispatch(const httplib::Request& req, httplib::Response& res) {
  RequestState* st = t_state;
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
  RequestState* st = t_state;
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
  RequestState* st = t_state;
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
  RequestState* st = t_state;
  const auto end = Clock::now();
  const double seconds =
      st != nullptr ? std::chrono::duration<double>(end - st->start).count() : 0.0;
  const std::string route =
      st != nullptr && st->route != nullptr ? st->route->options.metric_name : "unmatched";
  const std::string method = req.method.empty() ? "INVALID" : req.method;
  metrics_
      ->GetCounter("smiled_http_requests_total", "HTTP requests by route, method and status",
                   {{"route", route}, {"method", method}, {"status", std::to_string(res.status)}})
      .Inc();
  metrics_
      ->GetHistogram("smiled_http_request_duration_seconds",
                     "HTTP request latency (first byte in to last byte out) by route and method",
                     {{"route", route}, {"method", method}})
      .Observe(seconds);
  if (!opts_.access_log) return;
  auto logger = AccessLogger();
  if (!logger->should_log(spdlog::level::info)) return;
  const std::string id = st != nullptr ? st->request_id : std::string();
  const std::size_t bytes = res.body.size();
  if (CurrentLogFormat() == LogFormat::kJson) {
    nlohmann::json j = {{"request_id", id},     {"method", method},
                        {"path", req.path},     {"route", route},
                        {"status", res.status}, {"latency_ms", seconds * 1000.0},
                        {"bytes", bytes},       {"remote_addr", req.remote_addr}};
    logger->info(j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
  } else {
    logger->info("{} {} route={} status={} latency_ms={:.3f} bytes={} remote_addr={} request_id={}",
                 method, EscapeForLog(req.path), EscapeForLog(route), res.status, seconds * 1000.0,
                 bytes, req.remote_addr, id);
  }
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
  const std::string id = t_state != nullptr ? t_state->request_id : std::string();
  spdlog::error("http: request {} {} {}: exception escaped: {}", id, req.method,
                EscapeForLog(req.path), what);
  res = httplib::Response();
  res.version = "HTTP/1.1";
  Write(Problem(500, "", "the server could not complete the request"), res);
  if (t_state != nullptr) t_state->must_close = true;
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
