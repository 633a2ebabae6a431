#include "server/trainer/debouncer.h"

#include <algorithm>
#include <utility>

namespace smiled::server {

Debouncer::Debouncer(Options options, std::function<void()> job)
    : options_(options), job_(std::move(job)), thread_([this] { Loop(); }) {}

Debouncer::~Debouncer() { Stop(); }

void Debouncer::Notify() {
  {
    std::lock_guard lock(mu_);
    last_ = Clock::now();
    if (!first_) first_ = last_;
  }
  cv_.notify_all();
}

void Debouncer::Stop() {
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

std::uint64_t Debouncer::runs() const {
  std::lock_guard lock(mu_);
  return runs_;
}

void Debouncer::Loop() {
  std::unique_lock lock(mu_);
  while (!stopping_) {
    if (!first_) {
      cv_.wait(lock, [this] { return stopping_ || first_.has_value(); });
      continue;
    }
    const Clock::time_point due =
        std::min(last_ + options_.quiet, *first_ + options_.max_staleness);
    if (Clock::now() < due) {
      cv_.wait_until(lock, due);
      continue;  // re-evaluate: a Notify may have moved `last_`
    }
    first_.reset();
    lock.unlock();
    job_();
    lock.lock();
    ++runs_;
  }
}

}  // namespace smiled::server
