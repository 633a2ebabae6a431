// A character's base smile and its jitter (smiled/character.h).
#include "smiled/character.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>
#include <vector>

#include "format.h"

namespace smiled {
namespace {

// The nearest-point search's local refinement (CharacterBaseFrom).
constexpr int kRefineRounds = 10;
constexpr int kRefineStarts = 8;
constexpr std::uint64_t kRefineSeed = 0x7265666e;

constexpr std::uint64_t kFnvOffset = 0xcbf29ce484222325ULL;
constexpr std::uint64_t kFnvPrime = 0x100000001b3ULL;

std::uint64_t FnvBytes(std::uint64_t h, std::string_view bytes) {
  for (const char c : bytes) {
    h ^= static_cast<unsigned char>(c);
    h *= kFnvPrime;
  }
  return h;
}

// The length as 8 little-endian bytes, so that ("ab", "c") and ("a", "bc") differ.
std::uint64_t FnvLength(std::uint64_t h, std::size_t n) {
  for (int i = 0; i < 8; ++i) {
    h ^= (static_cast<std::uint64_t>(n) >> (8 * i)) & 0xffU;
    h *= kFnvPrime;
  }
  return h;
}

// SplitMix64's output function (Steele, Lea, Flood 2014).
std::uint64_t Mix64(std::uint64_t z) {
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

bool InBox(const Eigen::VectorXd& x, const Eigen::VectorXd& lower, const Eigen::VectorXd& upper) {
  return (x.array() >= lower.array()).all() && (x.array() <= upper.array()).all();
}

// The region point nearest `outside` on the segment [inside_point, outside] that bisection
// reaches: the bracket [lo, hi] of the segment parameter keeps lo accepted and hi rejected.
Eigen::VectorXd BisectToEdge(const Eigen::VectorXd& inside_point, const Eigen::VectorXd& outside,
                             const RegionTest& inside) {
  const Eigen::VectorXd step = outside - inside_point;
  const double length = step.norm();
  double lo = 0.0, hi = 1.0;
  Eigen::VectorXd x(inside_point.size());
  while ((hi - lo) * length > kBisectionTolerance) {
    const double mid = 0.5 * (lo + hi);
    x = inside_point + mid * step;
    if (inside(x.data())) {
      lo = mid;
    } else {
      hi = mid;
    }
  }
  return inside_point + lo * step;
}

}  // namespace

std::uint64_t CharacterHash(std::string_view id, std::string_view level) {
  std::uint64_t h = FnvBytes(kFnvOffset, "smiled.character");
  h = FnvLength(h, id.size());
  h = FnvBytes(h, id);
  h = FnvLength(h, level.size());
  h = FnvBytes(h, level);
  return Mix64(h);
}

Eigen::VectorXd CharacterAnchor(std::uint64_t hash, const Eigen::VectorXd& lower,
                                const Eigen::VectorXd& upper) {
  Rng rng = MakeRng(hash);
  Eigen::VectorXd a(lower.size());
  for (Eigen::Index k = 0; k < lower.size(); ++k) {
    a(k) = std::min(lower(k) + (upper(k) - lower(k)) * Uniform01(rng), upper(k));
  }
  return a;
}

Result<CharacterBase> CharacterBaseFrom(const Eigen::VectorXd& anchor, const Eigen::MatrixXd& pool,
                                        const RegionTest& inside) {
  if (!anchor.allFinite() || (pool.rows() > 0 && pool.cols() != anchor.size()) ||
      !pool.allFinite()) {
    return tl::unexpected(Status::InvalidArgument(
        "the pool must be finite points of the anchor's dimension", "pool"));
  }
  CharacterBase out;
  out.anchor = anchor;
  if (inside(anchor.data())) {
    out.point = anchor;
    return out;
  }
  // The pool rows by distance to the anchor (ties: the lower row); the first kBaseCandidates
  // that the test accepts are bisected towards the anchor.
  std::vector<std::size_t> rows(static_cast<std::size_t>(pool.rows()));
  std::iota(rows.begin(), rows.end(), std::size_t{0});
  std::vector<double> d2(rows.size());
  for (std::size_t i : rows) {
    d2[i] = (pool.row(static_cast<Eigen::Index>(i)).transpose() - anchor).squaredNorm();
  }
  std::stable_sort(rows.begin(), rows.end(),
                   [&](std::size_t a, std::size_t b) { return d2[a] < d2[b]; });
  double best = std::numeric_limits<double>::infinity();
  std::size_t tried = 0;
  for (std::size_t i = 0; i < rows.size() && tried < kBaseCandidates; ++i) {
    const Eigen::VectorXd start = pool.row(static_cast<Eigen::Index>(rows[i])).transpose();
    if (!inside(start.data())) continue;
    ++tried;
    Eigen::VectorXd edge = BisectToEdge(start, anchor, inside);
    const double d = (edge - anchor).norm();
    if (d < best) {
      best = d;
      out.point = std::move(edge);
    }
  }
  if (tried == 0) {
    return tl::unexpected(Status::FailedPrecondition(
        "the character's anchor is outside the region and no point of the region was found"));
  }
  // Local refinement: starts uniform in the ball of radius rho around the best edge point
  // (kept when the test accepts them), each bisected towards the anchor; rho halves per round.
  Rng rng = MakeRng(kRefineSeed);
  Eigen::VectorXd u(anchor.size());
  double rho = 0.5 * best;
  for (int round = 0; round < kRefineRounds; ++round, rho *= 0.5) {
    for (int j = 0; j < kRefineStarts; ++j) {
      do {
        for (Eigen::Index k = 0; k < u.size(); ++k) u(k) = UniformReal(rng, -1.0, 1.0);
      } while (u.squaredNorm() > 1.0);
      const Eigen::VectorXd start = out.point + rho * u;
      if (!inside(start.data())) continue;
      Eigen::VectorXd edge = BisectToEdge(start, anchor, inside);
      const double d = (edge - anchor).norm();
      if (d < best) {
        best = d;
        out.point = std::move(edge);
      }
    }
  }
  out.projected = true;
  out.distance = best;
  return out;
}

Status JitterOptions::Validate() const {
  if (!(radius > 0.0) || !(radius <= kMaxStyleRadius)) {
    return Status::InvalidArgument("must be a number in (0, " + FormatShort(kMaxStyleRadius) + "]",
                                   "radius");
  }
  if (count < 1 || count > 1000000) {
    return Status::InvalidArgument("must be in [1, 1000000]", "count");
  }
  return Status::Ok();
}

Result<JitterResult> SampleAroundBase(const Eigen::VectorXd& base, const Eigen::VectorXd& lower,
                                      const Eigen::VectorXd& upper, const RegionTest& inside,
                                      const JitterOptions& options, Rng& rng) {
  if (Status s = options.Validate(); !s.ok()) return tl::unexpected(s);
  if (base.size() == 0 || lower.size() != base.size() || upper.size() != base.size() ||
      !base.allFinite() || !InBox(base, lower, upper)) {
    return tl::unexpected(
        Status::InvalidArgument("the base must be a finite point of the domain box", "base"));
  }
  const std::size_t cap = options.max_attempts ? options.max_attempts : 2000 + 200 * options.count;
  const Eigen::Index dim = base.size();
  JitterResult out;
  out.points.resize(static_cast<Eigen::Index>(options.count), dim);
  Eigen::VectorXd u(dim), x(dim);
  while (out.accepted < options.count && out.proposals < cap) {
    // A uniform point of the unit ball: the cube [-1, 1]^d, kept inside the ball.
    do {
      for (Eigen::Index k = 0; k < dim; ++k) u(k) = UniformReal(rng, -1.0, 1.0);
    } while (u.squaredNorm() > 1.0);
    x = base + options.radius * u;
    ++out.proposals;
    if (!InBox(x, lower, upper) || !inside(x.data())) continue;
    out.points.row(static_cast<Eigen::Index>(out.accepted++)) = x.transpose();
  }
  out.acceptance_rate =
      out.proposals ? static_cast<double>(out.accepted) / static_cast<double>(out.proposals) : 0.0;
  if (out.accepted < options.count) {
    out.fell_back = true;
    out.message = "only " + std::to_string(out.accepted) + " of " + std::to_string(options.count) +
                  " smiles were found within style_radius " + FormatShort(options.radius) +
                  " of the base in " + std::to_string(out.proposals) +
                  " proposals (the part of the style ball inside the region is tiny); the other " +
                  std::to_string(options.count - out.accepted) +
                  " are the base itself: try a larger style_radius";
    for (auto i = static_cast<Eigen::Index>(out.accepted); i < out.points.rows(); ++i) {
      out.points.row(i) = base.transpose();
    }
  }
  return out;
}

}  // namespace smiled
