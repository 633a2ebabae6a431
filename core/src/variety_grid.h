// The variety grid of the trade-off curve (tradeoff.h): a seeded, stratified point set over
// the sampling domain, the exact integer moments of the grid points inside a region, and the
// enumeration of the grid points within r of a voter. Internal to core.
#ifndef SMILED_VARIETY_GRID_H_
#define SMILED_VARIETY_GRID_H_

#include <cstddef>
#include <cstdint>
#include <vector>

#include "smiled/pvl.h"
#include "smiled/random.h"

namespace smiled::internal {

// Fixed-point resolution of a grid coordinate: axis k of point p is the dyadic rational
// lower_k + width_k * (q_k + 1/2) / 2^kGridFixBits, q_k an integer in [0, 2^kGridFixBits).
inline constexpr int kGridFixBits = 20;

class VarietyGrid {
 public:
  using u128 = pcg_extras::pcg128_t;

  // 2^(bits * dim) points, bits = clamp(total_bits / dim, 1, 16) per axis: one uniform
  // point (jittered, from MakeRng(seed, a fixed stream)) in each cell of the regular
  // 2^bits-per-axis grid over the data's domain. Precondition: bits * dim <= 24.
  VarietyGrid(const PvlData& data, int total_bits, std::uint64_t seed);

  static int AxisBits(int total_bits, int dim);

  std::size_t size() const { return size_; }
  int dim() const { return dim_; }
  const double* point(std::size_t p) const {
    return x_.data() + p * static_cast<std::size_t>(dim_);
  }

  // Calls f(p) for every grid point p with PvlDistance(point(p), c) < r (the test PVL uses),
  // in increasing p.
  template <typename F>
  void ForEachWithin(const double* c, double r, F&& f) const {
    std::vector<int> lo(static_cast<std::size_t>(dim_)), hi(lo.size()), at(lo.size());
    if (!CellRange(c, r, lo.data(), hi.data())) return;
    at = lo;
    const auto d = static_cast<std::size_t>(dim_);
    while (true) {
      std::size_t base = 0;
      for (std::size_t k = 1; k < d; ++k) base |= static_cast<std::size_t>(at[k]) << (k * bits_);
      for (int i = lo[0]; i <= hi[0]; ++i) {
        const std::size_t p = base | static_cast<std::size_t>(i);
        if (PvlDistance(point(p), c, dim_) < r) f(p);
      }
      std::size_t k = 1;
      while (k < d && at[k] == hi[k]) {
        at[k] = lo[k];
        ++k;
      }
      if (k >= d) return;
      ++at[k];
    }
  }
  // The number of grid points ForEachWithin(c, r, ...) tests (an upper bound on its calls).
  std::size_t CandidatesWithin(const double* c, double r) const;

  // Exact moments of a set of grid points: the count and, per axis, the sums of q and q^2
  // (mod 2^128; exact for every set of this grid).
  struct Moments {
    std::int64_t count = 0;
    std::vector<u128> sums;  // dim sums of q, then dim sums of q^2
  };
  Moments EmptyMoments() const;
  void Add(std::size_t p, Moments* m) const;
  void Remove(std::size_t p, Moments* m) const;
  // Adds point p `times` times (negative: removes it).
  void Accumulate(std::size_t p, int times, Moments* m) const;
  // *m += delta.
  static void Plus(const Moments& delta, Moments* m);
  // Mean over axes of the variance, in scaled units, of the uniform distribution on the set's
  // points: (count * S2 - S1^2) / (count * (count - 1)) * (width / 2^kGridFixBits)^2, the
  // integer numerator exact. Precondition: count >= 2.
  double MeanVariance(const Moments& m) const;

 private:
  // Per axis the cells whose points may lie within r of c; false when none.
  bool CellRange(const double* c, double r, int* lo, int* hi) const;

  int dim_ = 0;
  int bits_ = 0;
  std::size_t size_ = 0;
  std::vector<double> x_;         // scaled coordinates, row-major
  std::vector<std::uint32_t> q_;  // fixed-point coordinates, row-major
  std::vector<double> lower_, width_;
};

}  // namespace smiled::internal

#endif  // SMILED_VARIETY_GRID_H_
