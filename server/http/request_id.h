// server/http/request_id.h — X-Request-Id values: a client's own id is echoed when it is
// safe to echo (1..128 of [A-Za-z0-9-_.:]), else the edge makes a new one (32 hex digits
// from a per-thread generator seeded by std::random_device).
#ifndef SMILED_SERVER_HTTP_REQUEST_ID_H_
#define SMILED_SERVER_HTTP_REQUEST_ID_H_

#include <string>
#include <string_view>

namespace smiled::server {

std::string NewRequestId();
bool ValidRequestId(std::string_view id);

}  // namespace smiled::server

#endif  // SMILED_SERVER_HTTP_REQUEST_ID_H_
