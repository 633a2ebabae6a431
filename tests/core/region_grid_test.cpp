// PosteriorSdGrid (smiled/region.h, "σ at a point, from a grid"): its interval against the σ
// that Predict and PredictBatch compute (the oracle), at random points, at the grid's nodes
// and cell faces, in 1, 2 and 3 dimensions and with anisotropic length scales; its width;
// and the sampler with a grid against the sampler without one (the grid may only change
// the speed: the same proposals, verdicts and points).
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <vector>

#include "region_fixture.h"
#include "smiled/region.h"

using namespace smiled;
using smiled::test::RegionSurvey;

namespace {

const RegionSurvey& Survey300() { return test::NoisySurvey300(); }

std::shared_ptr<const PosteriorSdGrid> GridOf(const RegionSurvey& s, SdGridOptions o = {}) {
  auto grid = PosteriorSdGrid::Build(s.gp, s.data->domain_lower(), s.data->domain_upper(), o);
  REQUIRE(grid);
  return *grid;
}

// Checks Sd(x) against Predict and PredictBatch at the rows of `points`; returns the
// median of (hi − lo) / σ.
double CheckPoints(const PosteriorSdGrid& grid, const Eigen::MatrixXd& points) {
  Eigen::VectorXd batch_sd;
  REQUIRE(grid.model().PredictBatch(points, nullptr, &batch_sd));
  std::vector<double> widths;
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    const Eigen::VectorXd x = points.row(i).transpose();
    const Interval b = grid.Sd(x.data());
    const double sd = grid.model().Predict(x.data()).sd;
    INFO("point " << i << ": sd " << sd << " batch " << batch_sd(i) << " in [" << b.lo << ", "
                  << b.hi << "]");
    REQUIRE(b.lo <= sd);
    REQUIRE(sd <= b.hi);
    REQUIRE(b.lo <= batch_sd(i));
    REQUIRE(batch_sd(i) <= b.hi);
    widths.push_back((b.hi - b.lo) / sd);
  }
  std::nth_element(widths.begin(), widths.begin() + static_cast<long>(widths.size() / 2),
                   widths.end());
  return widths[widths.size() / 2];
}

Eigen::MatrixXd UniformPoints(const Eigen::VectorXd& lo, const Eigen::VectorXd& hi, int count,
                              std::uint64_t seed) {
  Rng rng = MakeRng(seed, 3);
  Eigen::MatrixXd p(count, lo.size());
  for (int i = 0; i < count; ++i) {
    for (Eigen::Index k = 0; k < lo.size(); ++k) p(i, k) = UniformReal(rng, lo(k), hi(k));
  }
  return p;
}

RegionCover CoverOf(const RegionSurvey& s, RegionKind kind, int level, double c,
                    std::shared_ptr<const PosteriorSdGrid> grid) {
  RegionSpec spec = test::LevelSpec(s, kind, level, c);
  spec.sd_grid = std::move(grid);
  auto cover = RegionCover::Build(std::move(spec));
  REQUIRE(cover);
  return std::move(*cover);
}

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

}  // namespace

TEST_CASE("region grid: Sd holds for the computed sd at random points, nodes and cell faces",
          "[region]") {
  const RegionSurvey& s = Survey300();
  const auto grid = GridOf(s);
  const Eigen::VectorXd lo = s.data->domain_lower(), hi = s.data->domain_upper();
  CHECK(grid->nodes() <= SdGridOptions{}.max_nodes);
  CHECK(grid->spacing() <= 0.2 + 1e-12);
  const double median = CheckPoints(*grid, UniformPoints(lo, hi, 1500, 1));
  // Measured 0.21 at s = 0.2 on this survey; far wider would decide nothing.
  CHECK(median < 0.35);
  // Points on the lattice of cell faces and nodes (t = 0, ½, 1 of a step, per axis), and
  // the domain's corners.
  const int steps = 7;
  Eigen::MatrixXd lattice(steps * steps * steps + 8, 3);
  int row = 0;
  for (int a = 0; a < steps; ++a) {
    for (int b = 0; b < steps; ++b) {
      for (int c = 0; c < steps; ++c) {
        const int idx[3] = {a, b, c};
        for (int k = 0; k < 3; ++k) {
          lattice(row, k) = lo(k) + (hi(k) - lo(k)) * idx[k] / (steps - 1.0);
        }
        ++row;
      }
    }
  }
  for (int corner = 0; corner < 8; ++corner) {
    for (int k = 0; k < 3; ++k) lattice(row, k) = ((corner >> k) & 1) ? hi(k) : lo(k);
    ++row;
  }
  (void)CheckPoints(*grid, lattice);
}

TEST_CASE("region grid: outside its box or at NaN the interval is the prior's", "[region]") {
  const RegionSurvey& s = Survey300();
  const auto grid = GridOf(s);
  const double sf = std::sqrt(s.gp->KernelOfDistance(0.0));
  const Eigen::VectorXd hi = s.data->domain_upper();
  for (const Eigen::Vector3d& x :
       {Eigen::Vector3d(hi(0) + 0.01, 0.5, 0.5), Eigen::Vector3d(0.5, -1e-9, 0.5),
        Eigen::Vector3d(0.5, 0.5, std::nan(""))}) {
    const Interval b = grid->Sd(x.data());
    CHECK(b.lo == 0.0);
    CHECK(b.hi >= sf);
    CHECK(b.hi <= sf * (1.0 + 1e-9));
  }
}

TEST_CASE("region grid: 1-D and 2-D models, anisotropic length scales and a coarse grid",
          "[region]") {
  for (int dim : {1, 2, 3}) {
    Rng rng = MakeRng(71, static_cast<std::uint64_t>(dim));
    PerceptionData pd;
    const int n = 120;
    pd.x.resize(n, dim);
    pd.y.resize(n);
    pd.se = Eigen::VectorXd::Constant(n, 0.1);
    for (int i = 0; i < n; ++i) {
      double v = 0.0;
      for (int k = 0; k < dim; ++k) {
        pd.x(i, k) = Uniform01(rng);
        v += std::sin(3.0 * (k + 1) * pd.x(i, k));
      }
      pd.y(i) = v + 0.1 * (Uniform01(rng) - 0.5);
    }
    GpHyperparameters th;
    th.length_scales.resize(dim);
    for (int k = 0; k < dim; ++k) th.length_scales(k) = 0.15 + 0.2 * k;
    th.signal_sd = 1.3;
    th.noise_sd = 0.02;
    th.mean = 0.0;
    auto model = std::make_shared<const PerceptionModel>(*PerceptionModel::Condition(pd, th));
    const Eigen::VectorXd lo = Eigen::VectorXd::Constant(dim, -0.1);
    const Eigen::VectorXd hi = Eigen::VectorXd::Constant(dim, 1.1);
    for (std::size_t max_nodes : {std::size_t{64}, std::size_t{8192}}) {
      SdGridOptions o;
      o.max_nodes = max_nodes;
      auto grid = PosteriorSdGrid::Build(model, lo, hi, o);
      REQUIRE(grid);
      INFO("dim " << dim << " max_nodes " << max_nodes << " nodes " << (*grid)->nodes()
                  << " spacing " << (*grid)->spacing());
      CHECK((*grid)->nodes() <= max_nodes);
      // The asked step when the cap allows it, a coarser one when it does not.
      if (max_nodes == 8192 && dim < 3) CHECK((*grid)->spacing() <= 0.2 + 1e-12);
      if (max_nodes == 64 && dim == 3) CHECK((*grid)->spacing() > 0.2);
      (void)CheckPoints(**grid, UniformPoints(lo, hi, 400, 5 + dim));
    }
  }
}

TEST_CASE("region grid: the sampler's points and verdicts are the ones without the grid",
          "[region]") {
  const RegionSurvey& s = Survey300();
  const auto grid = GridOf(s);
  struct Case {
    RegionKind kind;
    int level;
    double c;
  };
  for (const Case& cs : {Case{RegionKind::kPvl, 1, 0.9}, Case{RegionKind::kPerception, 0, 0.9},
                         Case{RegionKind::kPerception, 3, 0.6}, Case{RegionKind::kPvl, 2, 0.5}}) {
    const RegionCover plain = CoverOf(s, cs.kind, cs.level, cs.c, nullptr);
    const RegionCover fast = CoverOf(s, cs.kind, cs.level, cs.c, grid);
    INFO("level " << cs.level << " c " << cs.c);
    REQUIRE(plain.stats().cover.empty == fast.stats().cover.empty);
    if (plain.stats().cover.empty) continue;
    const std::size_t count = 600;
    Rng r1 = MakeRng(7, cs.level), r2 = MakeRng(7, cs.level), r3 = MakeRng(7, cs.level);
    std::vector<double> p1(3 * count), p2(3 * count);
    std::unique_ptr<bool[]> a1(new bool[count]), a2(new bool[count]);
    plain.ProposeMany(r1, count, p1.data(), a1.get());
    fast.ProposeMany(r2, count, p2.data(), a2.get());
    for (std::size_t i = 0; i < count; ++i) {
      INFO("proposal " << i);
      for (int k = 0; k < 3; ++k) REQUIRE(SameBits(p1[3 * i + k], p2[3 * i + k]));
      REQUIRE(a1[i] == a2[i]);
      double x[3];
      REQUIRE(fast.ProposeOne(r3, x) == a1[i]);
      REQUIRE(a1[i] == fast.Contains(x));
    }
    SampleOptions so;
    so.count = 300;
    so.seed = 11;
    auto s1 = SampleRegion(plain, so);
    auto s2 = SampleRegion(fast, so);
    REQUIRE(s1);
    REQUIRE(s2);
    CHECK(s1->proposals == s2->proposals);
    REQUIRE(s1->scaled.rows() == s2->scaled.rows());
    for (Eigen::Index i = 0; i < s1->scaled.rows(); ++i) {
      for (int k = 0; k < 3; ++k) REQUIRE(SameBits(s1->scaled(i, k), s2->scaled(i, k)));
    }
  }
}

TEST_CASE("region grid: options, domains and specs are validated; a build can be cancelled",
          "[region]") {
  const RegionSurvey& s = Survey300();
  const Eigen::VectorXd lo = s.data->domain_lower(), hi = s.data->domain_upper();
  SdGridOptions o;
  o.spacing = 0.0;
  auto bad = PosteriorSdGrid::Build(s.gp, lo, hi, o);
  REQUIRE_FALSE(bad);
  CHECK(bad.error().field() == "spacing");
  o = {};
  o.max_nodes = 10;
  bad = PosteriorSdGrid::Build(s.gp, lo, hi, o);
  REQUIRE_FALSE(bad);
  CHECK(bad.error().field() == "max_nodes");
  bad = PosteriorSdGrid::Build(s.gp, lo.head(2), hi.head(2));
  REQUIRE_FALSE(bad);
  CHECK(bad.error().field() == "domain");
  bad = PosteriorSdGrid::Build(s.gp, hi, lo);
  REQUIRE_FALSE(bad);
  CHECK(bad.error().field() == "domain");
  bad = PosteriorSdGrid::Build(nullptr, lo, hi);
  REQUIRE_FALSE(bad);
  CHECK(bad.error().field() == "model");
  int asked = 0;
  bad = PosteriorSdGrid::Build(s.gp, lo, hi, {}, [&asked] { return ++asked > 2; });
  REQUIRE_FALSE(bad);
  CHECK(bad.error().code() == StatusCode::kUnavailable);
  CHECK(asked == 3);

  // A grid of another model is refused by the region.
  const RegionSurvey& other = test::NoisySurvey300();
  auto copy = std::make_shared<const PerceptionModel>(*other.gp);
  auto foreign = PosteriorSdGrid::Build(copy, lo, hi);
  REQUIRE(foreign);
  RegionSpec spec;
  spec.kind = RegionKind::kPerception;
  spec.perception = s.gp;
  spec.boundaries = s.boundaries;
  spec.level = 1;
  spec.domain_lower = lo;
  spec.domain_upper = hi;
  spec.sd_grid = *foreign;
  auto cover = RegionCover::Build(spec);
  REQUIRE_FALSE(cover);
  CHECK(cover.error().field() == "sd_grid");
}
