// server/http/httplib_override.h — the one place smiled reaches into cpp-httplib's
// internals: EdgeServer overrides httplib::Server::process_and_close_socket(), a PRIVATE
// virtual member of cpp-httplib 0.11.4 (C++ lets a derived class override a private
// virtual; it cannot call it). Re-check all of this when the library is upgraded.
//
// What it depends on in 0.11.4 (httplib.h):
//  - Server::listen_internal() accepts a socket and enqueues
//    `[=]{ process_and_close_socket(sock); }` on the TaskQueue made by new_task_queue;
//    our BoundedQueue (edge_transport.h) runs that task at once, on the accept thread,
//    when the queue is full: the override then answers the canned 503 without reading;
//  - process_and_close_socket() is where the library would run its own keep-alive loop
//    over a SocketStream (per-read timeout only, 8192-byte lines, no total header limit).
//    The override replaces that loop: it drives the PROTECTED Server::process_request()
//    with our ConnStream (total header deadline and byte cap), yields idle keep-alive
//    connections to waiting ones, and closes with a lingering drain after a rejection
//    whose body was not read;
//  - `svr_sock_` (protected, atomic socket_t) is the listening socket: RaiseBacklog()
//    listens again on it because the library compiles in a backlog of 5.
// Why: the library offers no public hook for per-connection limits or for answering an
// overloaded accept queue; everything else goes through its public handler API.
#ifndef SMILED_SERVER_HTTP_HTTPLIB_OVERRIDE_H_
#define SMILED_SERVER_HTTP_HTTPLIB_OVERRIDE_H_

#include <cstddef>

#include <httplib.h>

#include "server/http/edge_transport.h"

namespace smiled::server::edge {

// What the connection loop needs from the edge (EdgeCore implements it).
class ConnectionHost {
 public:
  virtual ~ConnectionHost() = default;
  // Overflow: answer 503 on the accept thread without reading; takes ownership of `fd`.
  virtual void RejectOverloaded(int fd) = 0;
  // Waits for the next request's first bytes; false = close the connection.
  virtual bool WaitForRequest(const ConnStream& strm, int fd, bool first) const = 0;
  // Closes `fd`, with a lingering drain when `linger`.
  virtual void CloseSocket(int fd, bool linger) = 0;
  virtual bool stopping() const = 0;
  virtual int read_ms() const = 0;
  virtual int write_ms() const = 0;
  virtual std::size_t max_header_bytes() const = 0;
  virtual std::size_t keep_alive_max_count() const = 0;
};

class EdgeServer final : public httplib::Server {
 public:
  explicit EdgeServer(ConnectionHost* host) : host_(host) {}

  // Listens again on the bound socket with `backlog` (Linux raises it).
  void RaiseBacklog(int backlog);

 private:
  bool process_and_close_socket(socket_t sock) override;
  ConnectionHost* host_;
};

}  // namespace smiled::server::edge

#endif  // SMILED_SERVER_HTTP_HTTPLIB_OVERRIDE_H_
