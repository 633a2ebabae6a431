// Tests of smiled/character.h: the hash against an independent Python reference
// (tests/golden/make_character_hash_golden.py), anchors, the nearest-point base against the
// closed-form nearest point of a ball region, and the jitter against its contract (inside the
// ball and the region, uniform over their intersection, an honest fallback).
#include <cmath>
#include <cstdint>
#include <set>
#include <string>
#include <vector>

#include <catch2/catch.hpp>

#include "smiled/character.h"
#include "smiled/random.h"

namespace smiled {
namespace {

const Eigen::VectorXd kLower = Eigen::VectorXd::Zero(3);
const Eigen::VectorXd kUpper = Eigen::VectorXd::Ones(3);

// The ball of radius r around c, as a region test.
RegionTest Ball(const Eigen::Vector3d& c, double r) {
  return [c, r](const double* x) { return (Eigen::Map<const Eigen::Vector3d>(x) - c).norm() < r; };
}

// `n` points uniform in the ball (rejection from its bounding cube).
Eigen::MatrixXd BallPool(const Eigen::Vector3d& c, double r, Eigen::Index n, std::uint64_t seed) {
  Rng rng = MakeRng(seed);
  Eigen::MatrixXd pool(n, 3);
  for (Eigen::Index i = 0; i < n;) {
    Eigen::Vector3d u(UniformReal(rng, -1, 1), UniformReal(rng, -1, 1), UniformReal(rng, -1, 1));
    if (u.norm() >= 1.0) continue;
    pool.row(i++) = (c + r * u).transpose();
  }
  return pool;
}

TEST_CASE("character: the hash matches the reference and separates fields", "[character]") {
  struct Golden {
    const char* id;
    const char* level;
    std::uint64_t hash;
  };
  // python3 tests/golden/make_character_hash_golden.py
  const Golden golden[] = {{"hero", "High", 0x01d3a6edb311ae54ULL},
                           {"", "", 0x29a631964fb83e63ULL},
                           {"ab", "c", 0x76ab52b18c7fc85bULL},
                           {"a", "bc", 0x79429a80b3a4fcdaULL},
                           {"se\xc3\xb1ora", "None", 0x1f191825bd2425e7ULL}};
  for (const Golden& g : golden) {
    INFO(g.id << " / " << g.level);
    CHECK(CharacterHash(g.id, g.level) == g.hash);
  }
  CHECK(CharacterHash("hero", "High") != CharacterHash("hero", "Low"));
  CHECK(CharacterHash(std::string("a\0b", 3), "x") != CharacterHash("a", "x"));
}

TEST_CASE("character: anchors are in the box, stable, and differ per id", "[character]") {
  std::set<std::vector<double>> seen;
  const Eigen::VectorXd lower = Eigen::Vector3d(-1, 0, 2);
  const Eigen::VectorXd upper = Eigen::Vector3d(1, 0.5, 3);
  for (int i = 0; i < 100; ++i) {
    const std::uint64_t h = CharacterHash("npc-" + std::to_string(i), "High");
    const Eigen::VectorXd a = CharacterAnchor(h, lower, upper);
    CHECK(a == CharacterAnchor(h, lower, upper));
    CHECK(((a.array() >= lower.array()).all() && (a.array() <= upper.array()).all()));
    seen.insert({a(0), a(1), a(2)});
  }
  CHECK(seen.size() == 100);
}

TEST_CASE("character: an anchor inside the region is the base", "[character]") {
  const Eigen::Vector3d c(0.5, 0.5, 0.5);
  const Eigen::VectorXd anchor = Eigen::Vector3d(0.55, 0.45, 0.5);
  auto base = CharacterBaseFrom(anchor, Eigen::MatrixXd(), Ball(c, 0.2));
  REQUIRE(base);
  CHECK(!base->projected);
  CHECK(base->point == anchor);
  CHECK(base->distance == 0.0);
}

TEST_CASE("character: an anchor outside moves to the region's nearest point", "[character]") {
  // The nearest point of a ball to an outside point a is c + r (a - c)/|a - c|.
  const Eigen::Vector3d c(0.5, 0.4, 0.6);
  const double r = 0.2;
  const RegionTest inside = Ball(c, r);
  const Eigen::MatrixXd pool = BallPool(c, r, kCharacterPoolSize, 5);
  for (int i = 0; i < 20; ++i) {
    const Eigen::VectorXd anchor =
        CharacterAnchor(CharacterHash("far-" + std::to_string(i), "High"), kLower, kUpper);
    if (inside(anchor.data())) continue;
    auto base = CharacterBaseFrom(anchor, pool, inside);
    REQUIRE(base);
    const Eigen::Vector3d nearest = c + r * (anchor - c).normalized();
    INFO("anchor " << anchor.transpose() << " base " << base->point.transpose());
    CHECK(base->projected);
    CHECK(inside(base->point.data()));
    CHECK(base->distance == Approx((base->point - anchor).norm()));
    // Exact distance to the ball: |a - c| - r.
    CHECK(base->distance >= (anchor - c).norm() - r - 1e-12);
    CHECK(base->distance <= (anchor - c).norm() - r + 1e-4);
    CHECK((base->point - nearest).norm() < 5e-3);
  }
}

TEST_CASE("character: no accepted pool point is an error, not a guess", "[character]") {
  const Eigen::VectorXd anchor = Eigen::Vector3d(0.9, 0.9, 0.9);
  const RegionTest nowhere = [](const double*) { return false; };
  auto base = CharacterBaseFrom(anchor, BallPool({0.5, 0.5, 0.5}, 0.1, 10, 1), nowhere);
  REQUIRE(!base);
  CHECK(base.error().code() == StatusCode::kFailedPrecondition);
  auto bad = CharacterBaseFrom(anchor, Eigen::MatrixXd::Zero(4, 2), nowhere);
  REQUIRE(!bad);
  CHECK(bad.error().field() == "pool");
}

TEST_CASE("character: jitter stays in the ball and region and is uniform there", "[character]") {
  // Region: the half-space x0 <= 0.5 (clipped to the unit box); base on its edge.
  const RegionTest half = [](const double* x) { return x[0] <= 0.5; };
  const Eigen::VectorXd base = Eigen::Vector3d(0.5, 0.5, 0.5);
  JitterOptions o;
  o.radius = 0.05;
  o.count = 20000;
  Rng rng = MakeRng(3, 9);
  auto j = SampleAroundBase(base, kLower, kUpper, half, o, rng);
  REQUIRE(j);
  CHECK(!j->fell_back);
  REQUIRE(j->points.rows() == 20000);
  std::size_t inner = 0;
  for (Eigen::Index i = 0; i < j->points.rows(); ++i) {
    const Eigen::VectorXd x = j->points.row(i).transpose();
    REQUIRE((x - base).norm() <= o.radius * (1 + 1e-12));
    REQUIRE(half(x.data()));
    if ((x - base).norm() < o.radius / 2) ++inner;
  }
  // Uniform in the half ball: P(|x - b| < r/2) = 1/8 (sd of the fraction ~ 0.0023).
  CHECK(static_cast<double>(inner) / 20000.0 == Approx(0.125).margin(0.01));
  // Half of the ball is in the region.
  CHECK(j->acceptance_rate == Approx(0.5).margin(0.02));
  // Same Rng state, same points.
  Rng again = MakeRng(3, 9);
  CHECK(SampleAroundBase(base, kLower, kUpper, half, o, again)->points == j->points);
}

TEST_CASE("character: jitter is clipped to the domain box", "[character]") {
  const RegionTest all = [](const double*) { return true; };
  const Eigen::VectorXd corner = Eigen::Vector3d(0, 0, 0);
  JitterOptions o;
  o.radius = 0.1;
  o.count = 500;
  Rng rng = MakeRng(4);
  auto j = SampleAroundBase(corner, kLower, kUpper, all, o, rng);
  REQUIRE(j);
  CHECK((j->points.array() >= 0.0).all());
  CHECK(j->acceptance_rate == Approx(0.125).margin(0.04));  // one octant of the ball
}

TEST_CASE("character: a tiny ball-region intersection falls back to the base", "[character]") {
  const Eigen::Vector3d b(0.3, 0.3, 0.3);
  const RegionTest speck = Ball(b, 1e-4);
  JitterOptions o;
  o.radius = 0.5;
  o.count = 5;
  o.max_attempts = 1000;
  Rng rng = MakeRng(1);
  auto j = SampleAroundBase(b, kLower, kUpper, speck, o, rng);
  REQUIRE(j);
  CHECK(j->fell_back);
  CHECK(j->proposals == 1000);
  CHECK(!j->message.empty());
  REQUIRE(j->points.rows() == 5);
  for (Eigen::Index i = 0; i < 5; ++i) CHECK(speck(j->points.row(i).transpose().eval().data()));
}

TEST_CASE("character: bad jitter options and bases are InvalidArgument", "[character]") {
  const RegionTest all = [](const double*) { return true; };
  const Eigen::VectorXd base = Eigen::Vector3d(0.5, 0.5, 0.5);
  for (double radius : {0.0, -0.1, kMaxStyleRadius * 1.01, std::nan("")}) {
    JitterOptions o;
    o.radius = radius;
    Rng rng = MakeRng(1);
    auto j = SampleAroundBase(base, kLower, kUpper, all, o, rng);
    REQUIRE(!j);
    CHECK(j.error().field() == "radius");
  }
  JitterOptions zero;
  zero.count = 0;
  CHECK(zero.Validate().field() == "count");
  Rng rng = MakeRng(1);
  auto outside = SampleAroundBase(Eigen::Vector3d(2, 0, 0), kLower, kUpper, all, {}, rng);
  REQUIRE(!outside);
  CHECK(outside.error().field() == "base");
}

}  // namespace
}  // namespace smiled
