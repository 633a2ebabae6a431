// server/http/edge_transport.cpp — stream, lingering close, bounded pool (see
// edge_transport.h).
#include "server/http/edge_transport.h"

#include <netdb.h>
#include <poll.h>
#include <pthread.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <utility>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "server/http/problem.h"

namespace smiled::server::edge {
namespace {

constexpr std::size_t kLingerMaxSockets = 512;
constexpr std::size_t kLingerMaxBytes = 1 << 20;

thread_local bool t_reject = false;  // BoundedQueue is running an overflow task

void Describe(const sockaddr_storage& addr, socklen_t len, std::string& ip, int& port) {
  char host[NI_MAXHOST];
  char serv[NI_MAXSERV];
  if (::getnameinfo(reinterpret_cast<const sockaddr*>(&addr), len, host, sizeof(host), serv,
                    sizeof(serv), NI_NUMERICHOST | NI_NUMERICSERV) == 0) {
    ip = host;
    port = std::atoi(serv);
  }
}

}  // namespace

int ToMillis(milliseconds ms) {
  return static_cast<int>(std::clamp<long long>(ms.count(), 0, 24LL * 3600 * 1000));
}

int PollFd(int fd, short events, int timeout_ms) {
  pollfd p{fd, events, 0};
  for (;;) {
    const int r = ::poll(&p, 1, timeout_ms);
    if (r < 0 && errno == EINTR) continue;
    return r;
  }
}

RequestState*& CurrentRequest() {
  thread_local RequestState* state = nullptr;
  return state;
}

bool RejectingOverflow() { return t_reject; }

// ---------------------------------------------------------------------------------------
std::string DiagnoseBind(const std::string& host, int port) {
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

std::string OverloadedResponse(const std::string& request_id, long long retry_after_s) {
  const std::string body =
      ProblemBody(503, "Service Unavailable",
                  fmt::format("the server is at capacity; retry in {} s", retry_after_s));
  return fmt::format(
      "HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/problem+json\r\n"
      "Content-Length: {}\r\nRetry-After: {}\r\nX-Request-Id: {}\r\n"
      "X-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\n{}",
      body.size(), retry_after_s, request_id, body);
}

std::string AbortedRequestLineResponse(const std::string& request_id, int status,
                                       const std::string& detail) {
  const std::string_view reason = ReasonPhrase(status);
  const std::string body = ProblemBody(status, reason, detail);
  return fmt::format(
      "HTTP/1.1 {} {}\r\nContent-Type: application/problem+json\r\nContent-Length: {}\r\n"
      "X-Request-Id: {}\r\nX-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\n{}",
      status, reason, body.size(), request_id, body);
}

// ---------------------------------------------------------------------------------------
ConnStream::ConnStream(int fd, int read_timeout_ms, int write_timeout_ms,
                       std::size_t max_header_bytes, RequestState* state)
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

bool ConnStream::is_readable() const {
  return pos_ < len_ || PollFd(fd_, POLLIN, read_timeout_ms_) > 0;
}

bool ConnStream::is_writable() const { return PollFd(fd_, POLLOUT, write_timeout_ms_) > 0; }

ssize_t ConnStream::Fill() {
  RequestState& st = *state_;
  for (;;) {
    int timeout = read_timeout_ms_;
    if (!st.headers_done) {
      const auto left = std::chrono::duration_cast<milliseconds>(st.header_deadline - Clock::now());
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
    return n;
  }
}

ssize_t ConnStream::read(char* ptr, size_t size) {
  if (pos_ >= len_) {
    if (const ssize_t r = Fill(); r <= 0) return r;
  }
  RequestState& st = *state_;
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

ssize_t ConnStream::write(const char* ptr, size_t size) {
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

void ConnStream::get_remote_ip_and_port(std::string& ip, int& port) const {
  ip = remote_ip_;
  port = remote_port_;
}

void ConnStream::get_local_ip_and_port(std::string& ip, int& port) const {
  ip = local_ip_;
  port = local_port_;
}

// ---------------------------------------------------------------------------------------
Lingerer::Lingerer(milliseconds linger, std::shared_ptr<EdgeStats> stats)
    : linger_(linger), stats_(std::move(stats)), thread_([this] { Run(); }) {}

Lingerer::~Lingerer() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  thread_.join();
  for (auto& it : pending_) ::close(it.fd);
}

void Lingerer::Add(int fd) {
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

bool Lingerer::Drain(Item& it, bool readable, Clock::time_point now) {
  if (now >= it.deadline) return true;
  if (!readable) return false;
  char sink[4096];
  for (;;) {
    const ssize_t n = ::recv(it.fd, sink, sizeof(sink), MSG_DONTWAIT);
    if (n > 0) {
      it.drained += static_cast<std::size_t>(n);
      if (it.drained > kLingerMaxBytes) return true;
      continue;
    }
    if (n < 0 && (errno == EAGAIN || errno == EINTR)) return false;
    return true;  // EOF or error
  }
}

void Lingerer::Run() {
  std::vector<Item> items;
  std::vector<pollfd> fds;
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
      if (Drain(items[i], r > 0 && fds[i].revents != 0, now)) {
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

// ---------------------------------------------------------------------------------------
BoundedQueue::BoundedQueue(std::size_t threads, std::size_t max_queued,
                           std::function<void()> on_idle, std::shared_ptr<EdgeStats> stats)
    : max_queued_(max_queued), on_idle_(std::move(on_idle)), stats_(std::move(stats)) {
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

void BoundedQueue::on_idle() {
  if (on_idle_) on_idle_();
}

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

}  // namespace smiled::server::edge
