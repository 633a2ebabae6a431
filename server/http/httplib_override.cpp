// server/http/httplib_override.cpp — our connection loop inside cpp-httplib 0.11.4 (see
// httplib_override.h for the internals it relies on).
#include "server/http/httplib_override.h"

#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>

#include <exception>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "server/http/request_id.h"

namespace smiled::server::edge {

namespace {

// The request line timed out or outgrew the header cap: httplib returns before any
// response, so answer 408/431 ourselves rather than close silently.
void AnswerAbortedLine(ConnStream& strm, const RequestState& st, std::size_t max_header_bytes) {
  const bool timeout = st.abort == RequestState::Abort::kHeaderTimeout;
  const std::string id = NewRequestId();
  const std::string resp = AbortedRequestLineResponse(
      id, timeout ? 408 : 431,
      timeout ? "the request line did not arrive in time"
              : fmt::format("the request line exceeds {} bytes", max_header_bytes));
  [[maybe_unused]] const ssize_t n = strm.write(resp.data(), resp.size());
  spdlog::info("http: request line from {} {}: answered {} (request id {})", st.remote_addr,
               timeout ? "timed out" : "too long", timeout ? 408 : 431, id);
}

}  // namespace

void EdgeServer::RaiseBacklog(int backlog) {
  const socket_t s = svr_sock_;
  if (s != INVALID_SOCKET && backlog > 5) ::listen(s, backlog);
}

bool EdgeServer::process_and_close_socket(socket_t sock) {
  if (RejectingOverflow()) {
    host_->RejectOverloaded(sock);
    return true;
  }
  int yes = 1;
  ::setsockopt(sock, IPPROTO_TCP, TCP_NODELAY, &yes, sizeof(yes));
  RequestState st;
  ConnStream strm(sock, host_->read_ms(), host_->write_ms(), host_->max_header_bytes(), &st);
  CurrentRequest() = &st;
  bool ret = false;
  bool linger = false;
  try {
    std::size_t remaining = host_->keep_alive_max_count();
    bool first = true;
    while (remaining > 0) {
      if (!host_->WaitForRequest(strm, sock, first)) break;
      st = RequestState{};
      st.start = Clock::now();
      st.header_deadline = st.start + milliseconds(host_->read_ms());
      st.remote_addr = strm.remote_ip();
      const bool close_connection = remaining == 1 || host_->stopping();
      bool connection_closed = false;
      ret = process_request(strm, close_connection, connection_closed, nullptr);
      if (st.abort != RequestState::Abort::kNone && !st.edge_wrote)
        AnswerAbortedLine(strm, st, host_->max_header_bytes());
      if (st.must_close || st.abort != RequestState::Abort::kNone) {
        linger = true;
        break;
      }
      if (!ret || connection_closed || close_connection) break;
      --remaining;
      first = false;
    }
  } catch (const std::exception& e) {
    spdlog::error("http: connection failed: {}", e.what());
    linger = true;
  } catch (...) {
    spdlog::error("http: connection failed");
    linger = true;
  }
  CurrentRequest() = nullptr;
  host_->CloseSocket(sock, linger);
  return ret;
}

}  // namespace smiled::server::edge
