#include "server/storage/group_commit.h"

#include <exception>
#include <utility>
#include <vector>

#include <fmt/format.h>

namespace smiled::server::storage {

namespace {

bool IsStorageFault(const Status& st) {
  return st.code() == StatusCode::kUnavailable || st.code() == StatusCode::kDataLoss;
}

// Runs a fixed statement (transaction control) through the connection's cache.
Status ExecCached(Connection& c, std::string_view sql) {
  auto stmt = c.Prepare(sql);
  if (!stmt) return stmt.error();
  return (*stmt)->Run();
}

Status AsFault(const Status& cause) {
  if (cause.code() == StatusCode::kDataLoss) return cause;
  return Status::Unavailable(
      fmt::format("write not committed, nothing was stored: {}", cause.message()));
}

}  // namespace

GroupCommitWriter::GroupCommitWriter(std::unique_ptr<Connection> connection,
                                     GroupCommitOptions options)
    : options_(options), connection_(std::move(connection)) {
  if (options_.max_jobs_per_transaction == 0) options_.max_jobs_per_transaction = 1;
  thread_ = std::thread([this] { Loop(); });
}

GroupCommitWriter::~GroupCommitWriter() { (void)Stop(); }

std::future<Status> GroupCommitWriter::Submit(Job job) {
  std::promise<Status> done;
  std::future<Status> result = done.get_future();
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_) {
      done.set_value(Status::Unavailable("the store is shutting down; nothing was stored"));
      return result;
    }
    if (queue_.size() >= options_.max_queued_jobs) {
      done.set_value(Status::Unavailable(
          fmt::format("the write queue is full ({} jobs waiting); retry later", queue_.size())));
      return result;
    }
    ++stats_.jobs_submitted;
    queue_.push_back(Pending{std::move(job), std::move(done)});
  }
  cv_.notify_one();
  return result;
}

void GroupCommitWriter::Loop() {
  for (;;) {
    std::deque<Pending> group;
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait(lock, [this] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopping and drained
      while (!queue_.empty() && group.size() < options_.max_jobs_per_transaction) {
        group.push_back(std::move(queue_.front()));
        queue_.pop_front();
      }
    }
    RunGroup(group);
  }
}

void GroupCommitWriter::RunGroup(std::deque<Pending>& group) {
  Connection& c = *connection_;
  std::vector<Status> results(group.size());
  Status fault;  // OK unless the whole group must fail

  if (Status begin = ExecCached(c, "BEGIN IMMEDIATE"); !begin.ok()) {
    fault = AsFault(begin);
  } else {
    for (std::size_t i = 0; i < group.size(); ++i) {
      if (Status sp = ExecCached(c, "SAVEPOINT job"); !sp.ok()) {
        fault = AsFault(sp);
        break;
      }
      Status st;
      try {
        st = group[i].job(c);
      } catch (const std::exception& e) {
        st = Status::Internal(fmt::format("write job threw: {}", e.what()));
      } catch (...) {
        st = Status::Internal("write job threw a non-standard exception");
      }
      if (IsStorageFault(st) || !c.in_transaction()) {
        fault = AsFault(st.ok() ? Status::Internal("write job ended the transaction") : st);
        break;
      }
      if (!st.ok()) {
        Status undo = ExecCached(c, "ROLLBACK TO job");
        if (undo.ok()) undo = ExecCached(c, "RELEASE job");
        if (!undo.ok()) {
          fault = AsFault(undo);
          break;
        }
      } else if (Status rel = ExecCached(c, "RELEASE job"); !rel.ok()) {
        fault = AsFault(rel);
        break;
      }
      results[i] = std::move(st);
    }
    if (fault.ok()) {
      if (Status commit = ExecCached(c, "COMMIT"); !commit.ok()) fault = AsFault(commit);
    }
    if (!fault.ok() && c.in_transaction()) (void)ExecCached(c, "ROLLBACK");
  }

  {
    std::lock_guard<std::mutex> lock(mu_);
    if (fault.ok()) {
      ++stats_.transactions;
      if (group.size() > stats_.max_jobs_in_transaction) {
        stats_.max_jobs_in_transaction = group.size();
      }
      for (const Status& st : results) {
        if (st.ok()) {
          ++stats_.jobs_succeeded;
        } else {
          ++stats_.jobs_rejected;
        }
      }
    } else {
      ++stats_.failed_transactions;
      stats_.jobs_failed += group.size();
    }
  }
  // Acknowledge only now: after COMMIT returned (or the group was rolled back).
  for (std::size_t i = 0; i < group.size(); ++i) {
    group[i].done.set_value(fault.ok() ? std::move(results[i]) : fault);
  }
}

Status GroupCommitWriter::Stop() {
  std::lock_guard<std::mutex> stop_lock(stop_mu_);
  if (stopped_) return Status::Ok();
  stopped_ = true;
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
  Status st;
  if (connection_) {
    auto rc = connection_->QueryText("PRAGMA wal_checkpoint(TRUNCATE)");
    if (!rc) st = rc.error();
    connection_.reset();
  }
  return st;
}

GroupCommitStats GroupCommitWriter::stats() const {
  std::lock_guard<std::mutex> lock(mu_);
  return stats_;
}

}  // namespace smiled::server::storage
