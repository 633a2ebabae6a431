// server/trainer/debouncer.h — runs a job on a background thread after ingest goes quiet.
//
// Notify() says "new data". The job runs once `quiet` has passed since the last Notify,
// or once `max_staleness` has passed since the first Notify that the job has not yet
// seen, whichever comes first (so a steady stream of ingests cannot postpone training
// for ever). Notifications that arrive while the job runs schedule one more run.
// The job is called on the debouncer's own thread, never concurrently with itself; it
// must not throw (an exception is caught, logged by the caller-supplied handler, and the
// thread goes on).
//
// Thread-safety: all public methods may be called from any thread.
#ifndef SMILED_SERVER_TRAINER_DEBOUNCER_H_
#define SMILED_SERVER_TRAINER_DEBOUNCER_H_

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <optional>
#include <thread>

namespace smiled::server {

class Debouncer {
 public:
  using Clock = std::chrono::steady_clock;

  struct Options {
    Clock::duration quiet = std::chrono::seconds(2);
    Clock::duration max_staleness = std::chrono::seconds(30);
  };

  Debouncer(Options options, std::function<void()> job);
  ~Debouncer();  // Stop()
  Debouncer(const Debouncer&) = delete;
  Debouncer& operator=(const Debouncer&) = delete;

  void Notify();
  // Stops the thread; a run in progress finishes, pending notifications are dropped.
  void Stop();
  // Runs completed so far (for tests and metrics).
  std::uint64_t runs() const;

 private:
  void Loop();

  const Options options_;
  const std::function<void()> job_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  bool stopping_ = false;                   // GUARDED_BY(mu_)
  std::optional<Clock::time_point> first_;  // GUARDED_BY(mu_): oldest unseen Notify
  Clock::time_point last_{};                // GUARDED_BY(mu_): newest Notify
  std::uint64_t runs_ = 0;                  // GUARDED_BY(mu_)
  std::thread thread_;
};

}  // namespace smiled::server

#endif  // SMILED_SERVER_TRAINER_DEBOUNCER_H_
