// server/http/signals.h — SIGTERM/SIGINT → a graceful-stop callback.
//
// The signal handler only writes the signal number to a self-pipe (async-signal-safe);
// a watcher thread reads it and runs the callback there, in ordinary thread context, so
// the callback may lock, log and call HttpServer::Stop(). Works whatever the signal mask
// of other threads is. A second signal while stopping exits at once (std::_Exit(128+sig))
// unless disabled, so an operator can always get out of a stuck shutdown.
//
//   auto watcher = SignalWatcher::Start([&](int sig) { server.Stop(); });
//   if (!watcher) return fail(watcher.error());
//   server.Listen();   // returns once Stop() was called and in-flight requests finished
//
// Thread-safety: at most one SignalWatcher exists at a time (Start fails otherwise).
// Destroying it restores the previous handlers and joins the thread.
#ifndef SMILED_SERVER_HTTP_SIGNALS_H_
#define SMILED_SERVER_HTTP_SIGNALS_H_

#include <atomic>
#include <functional>
#include <memory>
#include <thread>

#include "smiled/status.h"

namespace smiled::server {

struct SignalWatcherOptions {
  // After the first signal, a second SIGTERM/SIGINT terminates the process immediately.
  bool second_signal_exits = true;
};

class SignalWatcher {
 public:
  // Installs handlers for SIGTERM and SIGINT; `on_signal(signo)` runs on the watcher
  // thread for the first signal. Errors: another watcher is active, pipe/sigaction fail.
  static Result<std::unique_ptr<SignalWatcher>> Start(std::function<void(int)> on_signal,
                                                      SignalWatcherOptions options = {});
  ~SignalWatcher();
  SignalWatcher(const SignalWatcher&) = delete;
  SignalWatcher& operator=(const SignalWatcher&) = delete;

  // Signals seen so far.
  int signals_received() const { return received_.load(); }

 private:
  SignalWatcher() = default;
  void Run();

  std::function<void(int)> on_signal_;
  SignalWatcherOptions options_;
  int read_fd_ = -1;
  int write_fd_ = -1;
  std::atomic<int> received_{0};
  std::thread thread_;
};

}  // namespace smiled::server

#endif  // SMILED_SERVER_HTTP_SIGNALS_H_
