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
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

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

// The stop hooks of a process whose start-up work is long (`serve`: a start-up training of
// 2,000 faces takes 20-35 s): the first SIGTERM/SIGINT runs every hook registered so far,
// and a hook registered after it runs at once. Installed before that work, so a signal
// during it is not ignored (as PID 1 in a container, a signal without a handler is) and
// does not kill the process mid-way: the trainer's hook cancels the training, the server's
// stops it before or during Listen.
//
//   auto stop = StopHooks::Start();
//   auto cancel = (*stop)->Add([&] { trainer.Cancel(); });  // removed with `cancel`
//
// Hooks run on the watcher thread, under a mutex that Add and a handle's destruction also
// take, so a hook never runs after its handle is gone; hooks must therefore be short and
// must not call Add. Thread-safety: Add and stopping() from any thread.
class StopHooks {
 public:
  // Errors: as SignalWatcher::Start.
  static Result<std::unique_ptr<StopHooks>> Start();
  ~StopHooks();  // joins the watcher (before the hooks' state is destroyed)

  // Removes its hook when destroyed. Must not outlive the StopHooks.
  class Handle {
   public:
    Handle() = default;
    Handle(Handle&& other) noexcept;
    Handle& operator=(Handle&&) = delete;
    ~Handle();

   private:
    friend class StopHooks;
    Handle(StopHooks* owner, std::uint64_t id) : owner_(owner), id_(id) {}
    StopHooks* owner_ = nullptr;
    std::uint64_t id_ = 0;
  };
  // Runs `hook` on the first signal, or now (on this thread) when it already came.
  [[nodiscard]] Handle Add(std::function<void()> hook);
  // A signal came.
  bool stopping() const { return stopping_.load(); }

 private:
  StopHooks() = default;
  void OnSignal(int signo);
  void Remove(std::uint64_t id);

  std::mutex mu_;
  std::vector<std::pair<std::uint64_t, std::function<void()>>> hooks_;  // GUARDED_BY(mu_)
  std::uint64_t next_id_ = 1;                                           // GUARDED_BY(mu_)
  std::atomic<bool> stopping_{false};
  std::unique_ptr<SignalWatcher> watcher_;  // last: its thread calls OnSignal
};

}  // namespace smiled::server

#endif  // SMILED_SERVER_HTTP_SIGNALS_H_
