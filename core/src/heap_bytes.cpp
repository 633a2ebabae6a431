#include "smiled/heap_bytes.h"

#include <functional>

namespace smiled {

std::size_t HeapBytes(const std::string& s) {
  const char* self = reinterpret_cast<const char*>(&s);
  const char* data = s.data();
  // std::less: a total order even for pointers into different objects.
  const bool in_place = !std::less<const char*>()(data, self) &&
                        std::less<const char*>()(data, self + sizeof(std::string));
  return in_place ? 0 : s.capacity() + 1;
}

}  // namespace smiled
