// server/http/signals.cpp — self-pipe signal watcher (see signals.h).
#include "server/http/signals.h"

#include <fcntl.h>
#include <poll.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <string>
#include <utility>

#include <spdlog/spdlog.h>

namespace smiled::server {
namespace {

std::atomic<int> g_write_fd{-1};  // the active watcher's pipe, read by the handler
struct sigaction g_old_term;
struct sigaction g_old_int;

extern "C" void OnSignal(int signo) {
  const int saved = errno;
  const int fd = g_write_fd.load();
  if (fd >= 0) {
    const auto byte = static_cast<unsigned char>(signo);
    [[maybe_unused]] const ssize_t n = ::write(fd, &byte, 1);
  }
  errno = saved;
}

}  // namespace

Result<std::unique_ptr<SignalWatcher>> SignalWatcher::Start(std::function<void(int)> on_signal,
                                                            SignalWatcherOptions options) {
  std::unique_ptr<SignalWatcher> w(new SignalWatcher());
  w->on_signal_ = std::move(on_signal);
  w->options_ = options;
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC | O_NONBLOCK) != 0) {
    return Unexpected(Status::Internal(std::string("signal pipe: ") + std::strerror(errno)));
  }
  w->read_fd_ = fds[0];
  w->write_fd_ = fds[1];
  int expected = -1;
  if (!g_write_fd.compare_exchange_strong(expected, w->write_fd_)) {
    ::close(fds[0]);
    ::close(fds[1]);
    w->read_fd_ = w->write_fd_ = -1;
    return Unexpected(Status::FailedPrecondition("a SignalWatcher is already active"));
  }
  struct sigaction sa {};
  sa.sa_handler = &OnSignal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  if (::sigaction(SIGTERM, &sa, &g_old_term) != 0 || ::sigaction(SIGINT, &sa, &g_old_int) != 0) {
    const std::string err = std::strerror(errno);
    g_write_fd.store(-1);
    ::close(fds[0]);
    ::close(fds[1]);
    w->read_fd_ = w->write_fd_ = -1;
    return Unexpected(Status::Internal("sigaction: " + err));
  }
  w->thread_ = std::thread([raw = w.get()] { raw->Run(); });
  return w;
}

SignalWatcher::~SignalWatcher() {
  if (write_fd_ < 0) return;
  ::sigaction(SIGTERM, &g_old_term, nullptr);
  ::sigaction(SIGINT, &g_old_int, nullptr);
  g_write_fd.store(-1);
  const unsigned char stop = 0;  // 0 is no signal number: tells Run() to return
  [[maybe_unused]] const ssize_t n = ::write(write_fd_, &stop, 1);
  if (thread_.joinable()) thread_.join();
  ::close(read_fd_);
  ::close(write_fd_);
}

void SignalWatcher::Run() {
  for (;;) {
    pollfd p{read_fd_, POLLIN, 0};
    const int r = ::poll(&p, 1, -1);
    if (r < 0) {
      if (errno == EINTR) continue;
      spdlog::error("signal watcher: poll: {}", std::strerror(errno));
      return;
    }
    unsigned char byte = 0;
    const ssize_t n = ::read(read_fd_, &byte, 1);
    if (n <= 0) continue;
    if (byte == 0) return;
    const int signo = byte;
    const int count = ++received_;
    if (count == 1) {
      spdlog::info("received {}, stopping gracefully (send it again to exit now)",
                   signo == SIGTERM  ? "SIGTERM"
                   : signo == SIGINT ? "SIGINT"
                                     : "a signal");
      try {
        if (on_signal_) on_signal_(signo);
      } catch (const std::exception& e) {
        spdlog::error("signal callback failed: {}", e.what());
      }
    } else if (options_.second_signal_exits) {
      spdlog::warn("second signal during shutdown: exiting now");
      spdlog::default_logger()->flush();
      std::_Exit(128 + signo);
    }
  }
}

Result<std::unique_ptr<StopHooks>> StopHooks::Start() {
  std::unique_ptr<StopHooks> hooks(new StopHooks());
  StopHooks* self = hooks.get();
  auto watcher = SignalWatcher::Start([self](int signo) { self->OnSignal(signo); });
  if (!watcher) return Unexpected(watcher.error());
  hooks->watcher_ = std::move(*watcher);
  return hooks;
}

StopHooks::~StopHooks() { watcher_.reset(); }

void StopHooks::OnSignal(int signo) {
  spdlog::info("signal {}: finishing in-flight requests, then stopping", signo);
  std::lock_guard lock(mu_);
  stopping_ = true;
  for (const auto& [id, hook] : hooks_) hook();
}

StopHooks::Handle StopHooks::Add(std::function<void()> hook) {
  std::lock_guard lock(mu_);
  if (stopping_) hook();
  const std::uint64_t id = next_id_++;
  hooks_.emplace_back(id, std::move(hook));
  return Handle(this, id);
}

void StopHooks::Remove(std::uint64_t id) {
  std::lock_guard lock(mu_);
  hooks_.erase(
      std::remove_if(hooks_.begin(), hooks_.end(), [id](const auto& h) { return h.first == id; }),
      hooks_.end());
}

StopHooks::Handle::Handle(Handle&& other) noexcept
    : owner_(std::exchange(other.owner_, nullptr)), id_(other.id_) {}

StopHooks::Handle::~Handle() {
  if (owner_ != nullptr) owner_->Remove(id_);
}

}  // namespace smiled::server
