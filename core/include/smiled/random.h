// smiled/random.h — the seeded random source that every sampler takes explicitly.
//
// smiled never uses a global generator: callers construct an Rng from a 64-bit seed and
// pass it by reference. Rng is pcg64 (PCG XSL-RR 128/64) from pcg-cpp, and the helpers
// below turn its output into numbers without std:: distributions, whose algorithms are
// implementation-defined; so the same seed gives the same numbers on every platform and
// across library upgrades (DESIGN §4: same model + parameters + seed => same points).
//
// Thread-safety: an Rng is not thread-safe; give each thread its own.
#ifndef SMILED_RANDOM_H_
#define SMILED_RANDOM_H_

#include <cstdint>

#include <pcg_random.hpp>

namespace smiled {

using Rng = pcg64;

// A generator for `seed`; `stream` selects one of 2^63 independent sequences, so that
// e.g. fold i of a cross-validation can use stream i of the same seed.
inline Rng MakeRng(std::uint64_t seed, std::uint64_t stream = 0) {
  return Rng(pcg_extras::pcg128_t(seed), pcg_extras::pcg128_t(stream));
}

// Uniform on [0, 1), 53 random bits.
inline double Uniform01(Rng& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

// Uniform on [lo, hi).
inline double UniformReal(Rng& rng, double lo, double hi) {
  return lo + (hi - lo) * Uniform01(rng);
}

// Uniform integer in [0, n), n > 0, without modulo bias (Lemire's method).
inline std::uint64_t UniformIndex(Rng& rng, std::uint64_t n) {
  // 128-bit multiply-shift with rejection of the biased low range.
  std::uint64_t x = rng();
  pcg_extras::pcg128_t m = static_cast<pcg_extras::pcg128_t>(x) * n;
  auto low = static_cast<std::uint64_t>(m);
  if (low < n) {
    const std::uint64_t threshold = (0 - n) % n;
    while (low < threshold) {
      x = rng();
      m = static_cast<pcg_extras::pcg128_t>(x) * n;
      low = static_cast<std::uint64_t>(m);
    }
  }
  return static_cast<std::uint64_t>(m >> 64);
}

// Uniform integer in [0, n), n > 0, exactly: Lemire's method when n fits 64 bits, else
// masked rejection (fewer than 2 draws of 128 bits expected). The samplers' cell picks.
inline pcg_extras::pcg128_t UniformIndex128(Rng& rng, pcg_extras::pcg128_t n) {
  using u128 = pcg_extras::pcg128_t;
  if ((n >> 64) == 0) return UniformIndex(rng, static_cast<std::uint64_t>(n));
  int bits = 128;
  while (((n - 1) >> (bits - 1)) == 0) --bits;
  const u128 mask = bits == 128 ? ~u128{0} : ((u128{1} << bits) - 1);
  while (true) {
    const u128 hi = rng();
    const u128 v = ((hi << 64) | rng()) & mask;
    if (v < n) return v;
  }
}

}  // namespace smiled

#endif  // SMILED_RANDOM_H_
