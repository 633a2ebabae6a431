// server/http/utf8_text.h — the one UTF-8 check of the server, on utfcpp (libutfcpp-dev,
// header only). Strict: overlong forms, surrogates (U+D800..U+DFFF), code points past
// U+10FFFF and truncated sequences are all invalid.
//
//   if (!IsValidUtf8(path)) return Problem(400, "", "the path is not valid UTF-8");
//   out += ToValidUtf8(label);  // for output that must be UTF-8 (metrics, logs)
#ifndef SMILED_SERVER_HTTP_UTF8_TEXT_H_
#define SMILED_SERVER_HTTP_UTF8_TEXT_H_

#include <iterator>
#include <string>
#include <string_view>

#include <utf8.h>

namespace smiled::server {

inline bool IsValidUtf8(std::string_view s) { return utf8::is_valid(s.begin(), s.end()); }

// `s` with every invalid sequence replaced by U+FFFD (valid input is returned unchanged).
inline std::string ToValidUtf8(std::string_view s) {
  if (IsValidUtf8(s)) return std::string(s);
  std::string out;
  out.reserve(s.size() + 8);
  utf8::replace_invalid(s.begin(), s.end(), std::back_inserter(out), 0xFFFDU);
  return out;
}

}  // namespace smiled::server

#endif  // SMILED_SERVER_HTTP_UTF8_TEXT_H_
