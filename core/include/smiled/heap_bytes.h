// smiled/heap_bytes.h — the bytes a value holds on the heap: what its containers allocated
// (their capacities), not sizeof the value itself. For caches that bound their memory by
// what they hold (the server's rig cache charges each idle smile solver this way).
#ifndef SMILED_HEAP_BYTES_H_
#define SMILED_HEAP_BYTES_H_

#include <cstddef>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <Eigen/Core>

namespace smiled {

// Numbers hold nothing on the heap.
template <typename T>
requires std::is_arithmetic_v<T>
constexpr std::size_t HeapBytes(T) { return 0; }

// A string's own block (capacity + its terminator), 0 when it is held in place (the
// short-string buffer inside the object).
std::size_t HeapBytes(const std::string& s);

// A dense Eigen matrix or vector: its coefficients when sized at run time, else 0.
template <typename Derived>
std::size_t HeapBytes(const Eigen::PlainObjectBase<Derived>& m) {
  if constexpr (Derived::SizeAtCompileTime == Eigen::Dynamic) {
    return static_cast<std::size_t>(m.size()) * sizeof(typename Derived::Scalar);
  } else {
    return 0;
  }
}

template <typename A, typename B>
std::size_t HeapBytes(const std::pair<A, B>& p) {
  return HeapBytes(p.first) + HeapBytes(p.second);
}

// A vector's buffer (its capacity) and what its elements hold.
template <typename T>
std::size_t HeapBytes(const std::vector<T>& v) {
  std::size_t bytes = v.capacity() * sizeof(T);
  for (const T& e : v) bytes += HeapBytes(e);
  return bytes;
}

}  // namespace smiled

#endif  // SMILED_HEAP_BYTES_H_
