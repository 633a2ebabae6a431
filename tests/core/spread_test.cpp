// Tests of smiled/spread.h: the greedy farthest-point set against a brute-force optimum
// (the 2-approximation bound of Gonzalez 1985), the reported min_distance against a
// brute-force pairwise minimum, determinism, and the errors.
#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <vector>

#include <catch2/catch.hpp>

#include "smiled/random.h"
#include "smiled/spread.h"

namespace smiled {
namespace {

Eigen::MatrixXd UniformCube(std::size_t n, std::uint64_t seed) {
  Rng rng = MakeRng(seed);
  Eigen::MatrixXd m(static_cast<Eigen::Index>(n), 3);
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    for (Eigen::Index j = 0; j < 3; ++j) m(i, j) = Uniform01(rng);
  }
  return m;
}

// The best min pairwise distance of any 4 rows (brute force over all subsets).
double BestOfFour(const Eigen::MatrixXd& p) {
  double best = 0.0;
  const Eigen::Index n = p.rows();
  auto d = [&](Eigen::Index a, Eigen::Index b) { return (p.row(a) - p.row(b)).norm(); };
  for (Eigen::Index a = 0; a < n; ++a) {
    for (Eigen::Index b = a + 1; b < n; ++b) {
      for (Eigen::Index c = b + 1; c < n; ++c) {
        for (Eigen::Index e = c + 1; e < n; ++e) {
          best = std::max(best, std::min({d(a, b), d(a, c), d(a, e), d(b, c), d(b, e), d(c, e)}));
        }
      }
    }
  }
  return best;
}

TEST_CASE("spread: greedy farthest-point is within 2x of the brute-force optimum", "[spread]") {
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    const Eigen::MatrixXd pool = UniformCube(30, seed);
    auto s = SelectSpread(pool, 4);
    REQUIRE(s);
    REQUIRE(s->indices.size() == 4);
    CHECK(std::set<std::size_t>(s->indices.begin(), s->indices.end()).size() == 4);
    CHECK(s->indices.front() == 0);
    Eigen::MatrixXd chosen(4, 3);
    for (int k = 0; k < 4; ++k) chosen.row(k) = pool.row(static_cast<Eigen::Index>(s->indices[k]));
    // min_distance is the brute-force pairwise minimum of the chosen rows.
    double brute = std::numeric_limits<double>::infinity();
    for (int a = 0; a < 4; ++a) {
      for (int b = a + 1; b < 4; ++b)
        brute = std::min(brute, (chosen.row(a) - chosen.row(b)).norm());
    }
    CHECK(s->min_distance == Approx(brute).epsilon(1e-12));
    const double optimum = BestOfFour(pool);
    CHECK(s->min_distance <= optimum + 1e-12);
    CHECK(s->min_distance >= optimum / 2);
  }
}

TEST_CASE("spread: far larger gaps than iid draws of the same pool, deterministic", "[spread]") {
  // 50 x 8 uniform candidates: the spread set's smallest gap against the first 8 (iid).
  std::vector<double> ratio;
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    const Eigen::MatrixXd pool = UniformCube(400, seed);
    auto s = SelectSpread(pool, 8);
    REQUIRE(s);
    auto again = SelectSpread(pool, 8);
    CHECK(again->indices == s->indices);
    ratio.push_back(s->min_distance / MinPairwiseDistance(pool.topRows(8)));
  }
  std::sort(ratio.begin(), ratio.end());
  CHECK(0.5 * (ratio[9] + ratio[10]) >= 2.0);
}

TEST_CASE("spread: one point, duplicates and errors", "[spread]") {
  const Eigen::MatrixXd pool = UniformCube(5, 9);
  auto one = SelectSpread(pool, 1);
  REQUIRE(one);
  CHECK(one->indices == std::vector<std::size_t>{0});
  CHECK(std::isinf(one->min_distance));
  const Eigen::MatrixXd same = Eigen::MatrixXd::Zero(4, 3);
  auto dup = SelectSpread(same, 3);
  REQUIRE(dup);
  CHECK(std::set<std::size_t>(dup->indices.begin(), dup->indices.end()).size() == 3);
  CHECK(dup->min_distance == 0.0);
  CHECK(SelectSpread(pool, 0).error().field() == "count");
  CHECK(SelectSpread(pool, 6).error().field() == "count");
  Eigen::MatrixXd bad = pool;
  bad(2, 1) = std::nan("");
  CHECK(SelectSpread(bad, 2).error().field() == "pool");
}

}  // namespace
}  // namespace smiled
