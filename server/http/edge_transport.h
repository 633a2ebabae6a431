// server/http/edge_transport.h — the edge's transport under cpp-httplib 0.11.4: the
// per-request state the hooks share, the socket stream with a total header deadline and
// byte cap, the lingering close, and the bounded worker pool. Internal to server/http.
//
//  - ConnStream: the httplib::Stream that process_request() reads and writes through.
//    While the head is being read (RequestState::headers_done false) every read counts
//    against max_header_bytes and the header deadline; crossing either sets
//    RequestState::abort and fails the read (the edge then answers 431 / 408).
//  - Lingerer: closes sockets whose input we did not read (shutdown, then drain for at
//    most `linger` and 1 MiB) so the client reads our answer instead of a TCP reset.
//  - BoundedQueue: `threads` workers, at most `max_queued` waiting connections; when full,
//    enqueue() runs the task at once on the accept thread with RejectingOverflow() true.
#ifndef SMILED_SERVER_HTTP_EDGE_TRANSPORT_H_
#define SMILED_SERVER_HTTP_EDGE_TRANSPORT_H_

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <httplib.h>

#include "server/http/http.h"

namespace smiled::server {

struct RouteEntry;

namespace edge {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

// Milliseconds as an int for poll(), clamped to [0, 24 h].
int ToMillis(milliseconds ms);
// poll() one fd; >0 ready (or hang-up/error), 0 timeout, <0 error. Retries on EINTR.
int PollFd(int fd, short events, int timeout_ms);

// Why binding host:port failed, found by trying it with a plain socket ("the port is
// taken by another process", ...).
std::string DiagnoseBind(const std::string& host, int port);

// The complete 503 + Retry-After answer the accept thread writes when the queue is full.
std::string OverloadedResponse(const std::string& request_id, long long retry_after_s);
// The complete problem+json answer (with Connection: close) written straight to the socket
// when the request line itself never completed, so the library wrote nothing: 408 when it
// timed out, 431 when it outgrew max_header_bytes.
std::string AbortedRequestLineResponse(const std::string& request_id, int status,
                                       const std::string& detail);

// Per-request state, shared by the hooks cpp-httplib calls on the worker thread.
struct RequestState {
  Clock::time_point start = Clock::now();
  Clock::time_point header_deadline = Clock::time_point::max();
  std::size_t header_bytes = 0;
  bool headers_done = false;
  enum class Abort { kNone, kHeaderTimeout, kHeaderTooLarge } abort = Abort::kNone;
  bool admitted = false;      // admission ran
  bool accepted = false;      // ... and let the request through
  bool edge_wrote = false;    // the response came from us (not a library default)
  bool must_close = false;    // close (with lingering drain) after this response
  bool accepts_gzip = false;  // the library will gzip a compressible answer (see Write)
  std::string request_id;
  std::string remote_addr;  // from the socket (httplib fills its own only after parsing)
  const RouteEntry* route = nullptr;
  std::vector<std::string> params;
  Role role = Role::kNone;
};

// The request this worker thread is serving (null outside a connection).
RequestState*& CurrentRequest();

// Shared counters (kept alive by gauge callbacks that may outlive the server).
struct EdgeStats {
  std::atomic<std::size_t> queued{0};
  std::atomic<std::size_t> busy{0};
  std::atomic<std::size_t> lingering{0};
};

class ConnStream final : public httplib::Stream {
 public:
  ConnStream(int fd, int read_timeout_ms, int write_timeout_ms, std::size_t max_header_bytes,
             RequestState* state);

  bool is_readable() const override;
  bool is_writable() const override;
  ssize_t read(char* ptr, size_t size) override;
  ssize_t write(const char* ptr, size_t size) override;
  void get_remote_ip_and_port(std::string& ip, int& port) const override;
  void get_local_ip_and_port(std::string& ip, int& port) const override;
  socket_t socket() const override { return fd_; }

  bool has_buffered() const { return pos_ < len_; }
  const std::string& remote_ip() const { return remote_ip_; }

 private:
  static constexpr std::size_t kRecvBufferBytes = 16 << 10;
  // Refills buf_; false (with RequestState::abort set when it applies) on timeout/EOF.
  ssize_t Fill();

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

class Lingerer {
 public:
  Lingerer(milliseconds linger, std::shared_ptr<EdgeStats> stats);
  ~Lingerer();
  Lingerer(const Lingerer&) = delete;
  Lingerer& operator=(const Lingerer&) = delete;

  // Takes ownership of `fd` (already shut down for writing).
  void Add(int fd);

 private:
  struct Item {
    int fd;
    Clock::time_point deadline;
    std::size_t drained;
  };
  void Run();
  // Reads what `it` has pending; true when it is done (EOF, error, too much, deadline).
  static bool Drain(Item& it, bool readable, Clock::time_point now);

  milliseconds linger_;
  std::shared_ptr<EdgeStats> stats_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<Item> pending_;  // GUARDED_BY(mu_)
  std::size_t active_ = 0;     // GUARDED_BY(mu_)
  bool stop_ = false;          // GUARDED_BY(mu_)
  std::thread thread_;
};

// True while BoundedQueue runs an overflow task on the accept thread.
bool RejectingOverflow();

class BoundedQueue final : public httplib::TaskQueue {
 public:
  // `on_idle` runs on the accept thread every idle interval.
  BoundedQueue(std::size_t threads, std::size_t max_queued, std::function<void()> on_idle,
               std::shared_ptr<EdgeStats> stats);
  ~BoundedQueue() override = default;
  void enqueue(std::function<void()> fn) override;
  void shutdown() override;
  void on_idle() override;

 private:
  void Work();

  std::size_t max_queued_;
  std::function<void()> on_idle_;
  std::shared_ptr<EdgeStats> stats_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> jobs_;  // GUARDED_BY(mu_)
  bool shutdown_ = false;                   // GUARDED_BY(mu_)
  std::vector<std::thread> threads_;
};

}  // namespace edge
}  // namespace smiled::server

#endif  // SMILED_SERVER_HTTP_EDGE_TRANSPORT_H_
