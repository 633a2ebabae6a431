// server/storage/group_commit.h — the one writer of a smiled database (group commit).
//
// A GroupCommitWriter owns the write Connection and a thread. Callers Submit() write jobs
// and wait on the returned future. The thread takes every job queued so far (up to
// max_jobs_per_transaction) and runs them in ONE transaction:
//
//   BEGIN IMMEDIATE
//     SAVEPOINT job; job 1; RELEASE job      (a job that fails: ROLLBACK TO job; its
//     SAVEPOINT job; job 2; RELEASE job       effects vanish, the others are kept)
//     ...
//   COMMIT
//
// and completes each job's future only after COMMIT returned, so an acknowledgement sent
// on the strength of a future implies the data is committed (with synchronous=FULL:
// durable against power loss; NORMAL: against a process crash). If a job hits a storage
// fault (disk full, I/O error, read-only, corrupt: a kUnavailable/kDataLoss status), or
// BEGIN/COMMIT fail, the whole transaction is rolled back and EVERY job of the group gets
// kUnavailable (or kDataLoss): nothing of it is acknowledged.
//
// Thread-safety: Submit/Run/stats are thread-safe. Stop() is idempotent and may be called
// from any thread except the writer itself; jobs run on the writer thread only.
#ifndef SMILED_SERVER_STORAGE_GROUP_COMMIT_H_
#define SMILED_SERVER_STORAGE_GROUP_COMMIT_H_

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <future>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>

#include "server/storage/sqlite.h"
#include "smiled/status.h"

namespace smiled::server::storage {

struct GroupCommitOptions {
  // Submit() answers kUnavailable (a 503: retry later) when this many jobs are already
  // waiting.
  std::size_t max_queued_jobs = 10000;
  // At most this many jobs share one transaction.
  std::size_t max_jobs_per_transaction = 1000;
};

struct GroupCommitStats {
  std::uint64_t jobs_submitted = 0;
  std::uint64_t jobs_succeeded = 0;  // committed with an OK status
  std::uint64_t jobs_rejected = 0;   // the job's own error (rolled back to its savepoint)
  std::uint64_t jobs_failed = 0;     // lost to a failed transaction (storage fault)
  std::uint64_t transactions = 0;    // committed transactions
  std::uint64_t failed_transactions = 0;
  std::uint64_t max_jobs_in_transaction = 0;
};

class GroupCommitWriter {
 public:
  // A write job: runs on the writer thread inside a SAVEPOINT of the open transaction.
  // Returning a non-OK status rolls the job back; kUnavailable/kDataLoss (storage faults)
  // abort the whole group. Must not start or end transactions itself.
  using Job = std::function<Status(Connection&)>;

  GroupCommitWriter(std::unique_ptr<Connection> connection, GroupCommitOptions options);
  ~GroupCommitWriter();  // Stop()
  GroupCommitWriter(const GroupCommitWriter&) = delete;
  GroupCommitWriter& operator=(const GroupCommitWriter&) = delete;

  // Queues `job`. The future becomes ready after the transaction holding the job ended:
  // OK (committed), the job's own error (rolled back), or kUnavailable/kDataLoss (the
  // transaction failed; nothing committed). After Stop(): ready at once with kUnavailable;
  // queue full: ready at once with kUnavailable.
  std::future<Status> Submit(Job job);

  // Submit + wait, carrying a value out of the job: `fn` fills the Result; its value is
  // returned only if the job's transaction committed.
  template <typename T>
  Result<T> Run(std::function<Result<T>(Connection&)> fn) {
    auto value = std::make_shared<std::optional<T>>();
    std::future<Status> done = Submit([fn = std::move(fn), value](Connection& c) -> Status {
      Result<T> r = fn(c);
      if (!r) return r.error();
      *value = std::move(*r);
      return Status::Ok();
    });
    Status st = done.get();
    if (!st.ok()) return Unexpected(std::move(st));
    return std::move(**value);
  }

  // Stops accepting jobs, runs the ones already queued, joins the thread, checkpoints the
  // WAL (TRUNCATE) and closes the connection. Returns the checkpoint's status.
  Status Stop();

  GroupCommitStats stats() const;

 private:
  struct Pending {
    Job job;
    std::promise<Status> done;
  };

  void Loop();
  void RunGroup(std::deque<Pending>& group);

  GroupCommitOptions options_;
  std::unique_ptr<Connection> connection_;  // used by the writer thread only (until Stop)

  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Pending> queue_;  // GUARDED_BY(mu_)
  bool stopping_ = false;      // GUARDED_BY(mu_)
  GroupCommitStats stats_;     // GUARDED_BY(mu_)
  std::mutex stop_mu_;         // serialises Stop()
  bool stopped_ = false;       // GUARDED_BY(stop_mu_)
  std::thread thread_;
};

}  // namespace smiled::server::storage

#endif  // SMILED_SERVER_STORAGE_GROUP_COMMIT_H_
