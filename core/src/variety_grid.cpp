// The variety grid of the trade-off curve. See variety_grid.h and tradeoff.h.
#include "variety_grid.h"

#include <algorithm>
#include <cmath>

namespace smiled::internal {

namespace {
// The grid's own stream of MakeRng(seed, stream): "varietyg".
constexpr std::uint64_t kGridStream = 0x7661726965747967ULL;
}  // namespace

int VarietyGrid::AxisBits(int total_bits, int dim) {
  return std::clamp(total_bits / std::max(dim, 1), 1, 16);
}

VarietyGrid::VarietyGrid(const PvlData& data, int total_bits, std::uint64_t seed)
    : dim_(data.dim()), bits_(AxisBits(total_bits, data.dim())) {
  const auto d = static_cast<std::size_t>(dim_);
  size_ = std::size_t{1} << (static_cast<std::size_t>(bits_) * d);
  lower_.resize(d);
  width_.resize(d);
  for (std::size_t k = 0; k < d; ++k) {
    const auto e = static_cast<Eigen::Index>(k);
    lower_[k] = data.domain_lower()(e);
    width_[k] = data.domain_upper()(e) - data.domain_lower()(e);
  }
  x_.resize(size_ * d);
  q_.resize(size_ * d);
  Rng rng = MakeRng(seed, kGridStream);
  const int jitter_bits = kGridFixBits - bits_;
  const std::size_t mask = (std::size_t{1} << bits_) - 1;
  for (std::size_t p = 0; p < size_; ++p) {
    for (std::size_t k = 0; k < d; ++k) {
      const auto cell =
          static_cast<std::uint32_t>((p >> (k * static_cast<std::size_t>(bits_))) & mask);
      const auto jitter = static_cast<std::uint32_t>(rng() >> (64 - jitter_bits));
      const std::uint32_t q = (cell << jitter_bits) | jitter;
      q_[p * d + k] = q;
      x_[p * d + k] =
          lower_[k] + width_[k] * std::ldexp(static_cast<double>(q) + 0.5, -kGridFixBits);
    }
  }
}

bool VarietyGrid::CellRange(const double* c, double r, int* lo, int* hi) const {
  const int last = (1 << bits_) - 1;
  const double cells = std::ldexp(1.0, bits_);
  for (int k = 0; k < dim_; ++k) {
    const auto ku = static_cast<std::size_t>(k);
    if (!(width_[ku] > 0.0)) {  // a flat axis: every point has the same coordinate
      lo[k] = 0;
      hi[k] = last;
      continue;
    }
    // One cell of slack each side: the rounding of a point's coordinate stays in its cell
    // or next to it, and the exact distance test decides.
    const double a = std::floor((c[k] - r - lower_[ku]) / width_[ku] * cells) - 1.0;
    const double b = std::floor((c[k] + r - lower_[ku]) / width_[ku] * cells) + 1.0;
    if (b < 0.0 || a > last) return false;
    lo[k] = static_cast<int>(std::max(a, 0.0));
    hi[k] = static_cast<int>(std::min(b, static_cast<double>(last)));
  }
  return true;
}

std::size_t VarietyGrid::CandidatesWithin(const double* c, double r) const {
  std::vector<int> lo(static_cast<std::size_t>(dim_)), hi(lo.size());
  if (!CellRange(c, r, lo.data(), hi.data())) return 0;
  std::size_t n = 1;
  for (std::size_t k = 0; k < lo.size(); ++k) n *= static_cast<std::size_t>(hi[k] - lo[k] + 1);
  return n;
}

VarietyGrid::Moments VarietyGrid::EmptyMoments() const {
  Moments m;
  m.sums.assign(2 * static_cast<std::size_t>(dim_), 0);
  return m;
}

void VarietyGrid::Add(std::size_t p, Moments* m) const {
  const auto d = static_cast<std::size_t>(dim_);
  const std::uint32_t* q = q_.data() + p * d;
  ++m->count;
  for (std::size_t k = 0; k < d; ++k) {
    const u128 v = q[k];
    m->sums[k] += v;
    m->sums[d + k] += v * v;
  }
}

void VarietyGrid::Remove(std::size_t p, Moments* m) const {
  const auto d = static_cast<std::size_t>(dim_);
  const std::uint32_t* q = q_.data() + p * d;
  --m->count;
  for (std::size_t k = 0; k < d; ++k) {
    const u128 v = q[k];
    m->sums[k] -= v;
    m->sums[d + k] -= v * v;
  }
}

void VarietyGrid::Accumulate(std::size_t p, int times, Moments* m) const {
  for (; times > 0; --times) Add(p, m);
  for (; times < 0; ++times) Remove(p, m);
}

void VarietyGrid::Plus(const Moments& delta, Moments* m) {
  m->count += delta.count;
  for (std::size_t k = 0; k < delta.sums.size(); ++k) m->sums[k] += delta.sums[k];
}

double VarietyGrid::MeanVariance(const Moments& m) const {
  const auto d = static_cast<std::size_t>(dim_);
  const auto n = static_cast<u128>(m.count);
  const double denominator = static_cast<double>(m.count) * static_cast<double>(m.count - 1);
  double sum = 0.0;
  for (std::size_t k = 0; k < d; ++k) {
    const u128 numerator = n * m.sums[d + k] - m.sums[k] * m.sums[k];  // >= 0 (Cauchy-Schwarz)
    const double unit = std::ldexp(width_[k], -kGridFixBits);
    sum += static_cast<double>(numerator) / denominator * unit * unit;
  }
  return sum / static_cast<double>(d);
}

}  // namespace smiled::internal
