// Tests of smiled/sampler.h: the exact cover sampler against naive box rejection and a
// brute-force PVL oracle (DESIGN §4 "exact, fast sampler").
#include <catch2/catch.hpp>

#include <algorithm>
#include <boost/math/distributions/chi_squared.hpp>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "smiled/sampler.h"
#include "sweep_fixture.h"

using namespace smiled;
using smiled::test::Sweep;
using smiled::test::SweepData;

namespace {

PvlClassifier Train(int level, int m, double r, int n = 6, double t = 0.3) {
  PvlOptions o;
  o.m = m;
  if (r > 0) o.r = r;
  o.n = n;
  o.t = t;
  return *PvlClassifier::Train(SweepData(), level, o);
}

// PVL by brute force over the classifier's voters (no k-d tree, no cover).
bool Oracle(const PvlClassifier& c, const double* x) {
  int w = 0, v = 0;
  for (int i = 0; i < c.num_voters(); ++i) {
    if (PvlDistance(x, c.voter_point(i), c.dim()) < c.params().r) {
      ++w;
      v += c.voter_is_positive(i) ? 1 : 0;
    }
  }
  return w >= c.params().n && static_cast<double>(v) / w >= c.params().t;
}

// Every cell of `cover` (about `cells_tested` of them, by stride) agrees with the oracle
// at 4 random points, and so does the classifier's own Predict; counts the points by the
// state of their cell.
struct CellCounts {
  int in = 0, out = 0, boundary = 0;
};
CellCounts CheckCellsAgainstOracle(const PvlClassifier& clf, const PvlCover& cover, Rng& rng,
                                   std::size_t cells_tested) {
  CellCounts n;
  const std::size_t cells = cover.num_cells();
  const std::size_t stride = std::max<std::size_t>(1, cells / cells_tested);
  for (std::size_t i = 0; i < cells; i += stride) {
    const CoverCell c = cover.cell(i);
    for (int k = 0; k < 4; ++k) {
      Eigen::VectorXd x(3);
      for (int j = 0; j < 3; ++j) x(j) = UniformReal(rng, c.lower(j), c.upper(j));
      const bool truth = Oracle(clf, x.data());
      INFO("cell " << i);
      if (c.state == CellState::kIn) {
        REQUIRE(truth);
        ++n.in;
      } else if (c.state == CellState::kOut) {
        REQUIRE_FALSE(truth);
        ++n.out;
      } else {
        REQUIRE(cover.CellPredict(i, x.data()) == truth);
        ++n.boundary;
      }
      REQUIRE(clf.Predict(x) == truth);
    }
  }
  return n;
}

// Two-sample chi-square homogeneity test over a g^3 grid of the unit cube; bins with a
// pooled count below 10 are merged into one. Returns the p-value.
double ChiSquareP(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, int g) {
  const int bins = g * g * g;
  std::vector<double> ca(static_cast<size_t>(bins)), cb(static_cast<size_t>(bins));
  auto bin = [&](const Eigen::MatrixXd& x, Eigen::Index i) {
    int k = 0;
    for (int j = 0; j < 3; ++j) k = k * g + std::clamp(static_cast<int>(x(i, j) * g), 0, g - 1);
    return static_cast<size_t>(k);
  };
  for (Eigen::Index i = 0; i < a.rows(); ++i) ca[bin(a, i)] += 1;
  for (Eigen::Index i = 0; i < b.rows(); ++i) cb[bin(b, i)] += 1;
  std::vector<std::pair<double, double>> cells;
  std::pair<double, double> rest{0, 0};
  for (int k = 0; k < bins; ++k) {
    if (ca[static_cast<size_t>(k)] + cb[static_cast<size_t>(k)] >= 10) {
      cells.emplace_back(ca[static_cast<size_t>(k)], cb[static_cast<size_t>(k)]);
    } else {
      rest.first += ca[static_cast<size_t>(k)];
      rest.second += cb[static_cast<size_t>(k)];
    }
  }
  if (rest.first + rest.second > 0) cells.push_back(rest);
  const double na = static_cast<double>(a.rows()), nb = static_cast<double>(b.rows());
  double chi2 = 0.0;
  for (auto [x, y] : cells) {
    const double ea = (x + y) * na / (na + nb), eb = (x + y) * nb / (na + nb);
    chi2 += (x - ea) * (x - ea) / ea + (y - eb) * (y - eb) / eb;
  }
  if (cells.size() < 2) return 1.0;
  boost::math::chi_squared dist(static_cast<double>(cells.size() - 1));
  return boost::math::cdf(boost::math::complement(dist, chi2));
}

}  // namespace

TEST_CASE("sampler: cover cells classified in/out agree with brute-force PVL", "[sampler]") {
  struct Case {
    int level, m;
    double r;
  };
  const Case cases[] = {{0, 8, 0}, {1, 8, 0}, {2, 8, 0.4}, {3, 8, 0.4}, {1, 3, 0}, {3, 20, 0.3}};
  Rng rng = MakeRng(5);
  for (const Case& cs : cases) {
    const PvlClassifier clf = Train(cs.level, cs.m, cs.r);
    CoverOptions co;
    co.keep_out_cells = true;
    const PvlCover cover = *PvlCover::Build(clf, co);
    INFO("level " << cs.level << " m " << cs.m);
    const CellCounts n = CheckCellsAgainstOracle(clf, cover, rng, 1500);
    CHECK(n.in > 0);
    CHECK(n.out > 0);
    CHECK(n.boundary > 0);
  }
}

TEST_CASE("sampler: exact sampler matches naive box rejection (chi-square)", "[sampler]") {
  // Tolerance: each case fails when the two-sample chi-square p-value over an 8x8x8 grid is
  // below 1e-3 (fixed seeds, so the outcome is deterministic). The power check below shows
  // the test rejects the cover's proposal distribution (no point test in boundary cells).
  struct Case {
    int level, m;
    double r;
  };
  const Case cases[] = {{0, 8, 0}, {1, 8, 0}, {2, 8, 0},   {3, 8, 0},
                        {3, 3, 0}, {1, 3, 0}, {2, 8, 0.4}, {3, 12, 0.4}};
  const std::size_t count = 8000;
  for (const Case& cs : cases) {
    const PvlClassifier clf = Train(cs.level, cs.m, cs.r);
    const PvlCover cover = *PvlCover::Build(clf);
    SampleOptions so;
    so.count = count;
    so.seed = 1000 + static_cast<std::uint64_t>(cs.level);
    const SampleResult exact = *SampleExact(cover, so);
    so.seed = 2000 + static_cast<std::uint64_t>(cs.level);
    const SampleResult naive = *SampleNaive(clf, so);
    REQUIRE(exact.termination == SampleTermination::kCompleted);
    REQUIRE(naive.termination == SampleTermination::kCompleted);
    const double p = ChiSquareP(exact.scaled, naive.scaled, 8);
    INFO("level " << cs.level << " m " << cs.m << " r " << clf.params().r << " p " << p
                  << " exact acceptance " << exact.acceptance_rate << " naive "
                  << naive.acceptance_rate);
    CHECK(p > 1e-3);
    CHECK(exact.acceptance_rate >= 0.5);
    for (Eigen::Index i = 0; i < exact.scaled.rows(); ++i) {
      Eigen::VectorXd x = exact.scaled.row(i).transpose();
      REQUIRE(Oracle(clf, x.data()));
    }
  }
  // Power: the proposals alone (boundary cells accepted unconditionally) must be rejected.
  const PvlClassifier clf = Train(2, 8, 0.4);
  const PvlCover cover = *PvlCover::Build(clf);
  Rng rng = MakeRng(77);
  Eigen::MatrixXd proposals(static_cast<Eigen::Index>(count), 3);
  for (Eigen::Index i = 0; i < proposals.rows(); ++i) {
    double x[3];
    (void)cover.ProposeOne(rng, x);
    proposals.row(i) << x[0], x[1], x[2];
  }
  SampleOptions so;
  so.count = count;
  so.seed = 3;
  CHECK(ChiSquareP(proposals, SampleNaive(clf, so)->scaled, 8) < 1e-6);
}

TEST_CASE("sampler: acceptance >= 0.5 for every level at r = auto and r = 0.4", "[sampler]") {
  for (double r : {0.0, 0.4}) {
    for (int level = 0; level < 4; ++level) {
      const PvlCover cover = *PvlCover::Build(Train(level, 8, r));
      SampleOptions so;
      so.count = 20000;
      so.seed = 9;
      const SampleResult s = *SampleExact(cover, so);
      INFO("r " << r << " level " << level << " estimate " << cover.stats().acceptance_estimate
                << " build ms " << cover.stats().build_seconds * 1e3);
      CHECK(s.termination == SampleTermination::kCompleted);
      CHECK(s.acceptance_rate >= 0.5);
      CHECK(cover.stats().target_met);
      CHECK(std::abs(s.acceptance_rate - cover.stats().acceptance_estimate) < 0.1);
    }
  }
}

TEST_CASE("sampler: same model, parameters and seed give byte-identical points", "[sampler]") {
  const PvlClassifier clf = Train(3, 8, 0);
  const PvlCover cover = *PvlCover::Build(clf);
  SampleOptions so;
  so.count = 2000;
  so.seed = 42;
  const SampleResult a = *SampleExact(cover, so);
  const SampleResult b = *SampleExact(cover, so);
  auto same = [](const Eigen::MatrixXd& x, const Eigen::MatrixXd& y) {
    return x.rows() == y.rows() && x.cols() == y.cols() &&
           std::memcmp(x.data(), y.data(), sizeof(double) * static_cast<size_t>(x.size())) == 0;
  };
  CHECK(same(a.points, b.points));
  CHECK(same(a.scaled, b.scaled));
  so.seed = 43;
  CHECK_FALSE(same(a.scaled, SampleExact(cover, so)->scaled));
  so.seed = 42;

  // Rebuilt from the plain numbers a server persists: ids, raw features, labels, params,
  // scaling lower/upper.
  const PvlDataset& orig = SweepData().dataset();
  PvlDataset copy;
  copy.ids = orig.ids;
  copy.features = orig.features;
  copy.labels = orig.labels;
  copy.num_levels = orig.num_levels;
  const Eigen::VectorXd lower = orig.scaling.lower, upper = orig.scaling.upper;
  copy.scaling = *Scaling::FromParameters(ScalingMethod::kMinMax, lower, upper);
  PvlOptions o;
  o.m = clf.params().m;
  o.n = clf.params().n;
  o.t = clf.params().t;
  const PvlClassifier clf2 = *PvlClassifier::Train(*PvlData::Create(copy), 3, o);
  const PvlCover cover2 = *PvlCover::Build(clf2);
  CHECK(cover2.num_cells() == cover.num_cells());
  CHECK(clf2.report().kept == clf.report().kept);
  CHECK(same(SampleExact(cover2, so)->points, a.points));
  // ... and with the resolved r given explicitly.
  o.r = clf.params().r;
  const PvlCover cover3 = *PvlCover::Build(*PvlClassifier::Train(*PvlData::Create(copy), 3, o));
  CHECK(same(SampleExact(cover3, so)->points, a.points));
  // The naive sampler is deterministic too.
  CHECK(same(SampleNaive(clf, so)->points, SampleNaive(clf2, so)->points));
}

TEST_CASE("sampler: points come back in raw units inside the domain", "[sampler]") {
  const PvlClassifier clf = Train(3, 8, 0);
  SampleOptions so;
  so.count = 500;
  const SampleResult s = *SampleExact(*PvlCover::Build(clf), so);
  const Scaling& sc = SweepData().scaling();
  for (Eigen::Index i = 0; i < s.points.rows(); ++i) {
    for (int j = 0; j < 3; ++j) {
      CHECK(s.points(i, j) >= sc.lower(j));
      CHECK(s.points(i, j) <= sc.upper(j));
    }
    CHECK(clf.PredictRaw(s.points.row(i).transpose()));
  }
}

TEST_CASE("sampler: an empty region is reported with its parameters", "[sampler]") {
  const PvlClassifier clf = Train(3, 8, 0.1, 60, 0.3);
  const PvlCover cover = *PvlCover::Build(clf);
  CHECK(cover.stats().empty);
  SampleOptions so;
  so.count = 10;
  const SampleResult s = *SampleExact(cover, so);
  CHECK(s.termination == SampleTermination::kEmptyRegion);
  CHECK(s.points.rows() == 0);
  CHECK(s.proposals == 0);
  for (const char* part : {"level 3", "m=8", "r=0.1", "n=60", "t=0.3"}) {
    CHECK(s.message.find(part) != std::string::npos);
  }
  so.max_attempts = 5000;
  const SampleResult naive = *SampleNaive(clf, so);
  CHECK(naive.termination == SampleTermination::kAttemptCapReached);
  CHECK(naive.proposals == 5000);
  CHECK(naive.message.find("n=60") != std::string::npos);
  // m = 1 with n = 6, t = 0.3: one vote can never reach 0.3 of >= 6 witnesses.
  CHECK(PvlCover::Build(Train(0, 1, 0))->stats().empty);
}

TEST_CASE("sampler: tiny r, single class, m >= #positives", "[sampler]") {
  for (double r : {1e-3, 1e-6}) {
    const PvlClassifier clf = Train(3, 8, r, 1, 0.3);
    const PvlCover cover = *PvlCover::Build(clf);
    REQUIRE_FALSE(cover.stats().empty);
    SampleOptions so;
    so.count = 1000;
    const SampleResult s = *SampleExact(cover, so);
    INFO("r " << r << " depth " << cover.stats().depth << " cells " << cover.num_cells());
    CHECK(s.termination == SampleTermination::kCompleted);
    CHECK(s.acceptance_rate >= 0.5);
    for (Eigen::Index i = 0; i < s.scaled.rows(); ++i) {
      Eigen::VectorXd x = s.scaled.row(i).transpose();
      REQUIRE(Oracle(clf, x.data()));
    }
  }
  PvlDataset ds = Sweep();
  ds.labels.assign(64, 0);
  ds.num_levels = 1;
  const PvlData one = *PvlData::Create(ds);
  PvlOptions o;
  o.m = 1000;
  const PvlClassifier all = *PvlClassifier::Train(one, 0, o);
  CHECK(all.report().kept.size() == 64);
  SampleOptions so;
  so.count = 1000;
  const SampleResult s = *SampleExact(*PvlCover::Build(all), so);
  CHECK(s.termination == SampleTermination::kCompleted);
  CHECK(s.acceptance_rate >= 0.5);
}

TEST_CASE("sampler: options are validated", "[sampler]") {
  const PvlClassifier clf = Train(3, 8, 0);
  CoverOptions co;
  co.min_acceptance = 1.5;
  CHECK(PvlCover::Build(clf, co).error().field() == "min_acceptance");
  co = {};
  co.max_depth = 51;
  CHECK_FALSE(PvlCover::Build(clf, co));
  SampleOptions so;
  so.count = 200'000'000;
  CHECK(SampleNaive(clf, so).error().field() == "count");
  so.count = 0;
  const SampleResult none = *SampleExact(*PvlCover::Build(clf), so);
  CHECK(none.termination == SampleTermination::kCompleted);
  CHECK(none.points.rows() == 0);
}

// Regression (issue 14): a face at 1e155 in unscaled facial space (the server's
// `--scaling none` with an extreme lip_corner_extension) must build a cover and sample, or
// fail with a Status; it crashed the process before.
TEST_CASE("sampler: a far face in unscaled space builds and samples", "[sampler]") {
  PvlDataset ds;
  ds.features.resize(10, 3);
  for (int i = 0; i < 10; ++i) {
    ds.features.row(i) << 0.0, 0.34 + 0.02 * i, 0.01 * (i % 3);
    ds.ids.push_back("f" + std::to_string(i));
    ds.labels.push_back(i < 5 ? 0 : 1);
  }
  ds.features(9, 1) = 1e155;
  ds.num_levels = 2;
  ds.scaling = *Scaling::Fit(ScalingMethod::kNone, ds.features);
  auto data = PvlData::Create(ds);
  REQUIRE(data);
  PvlOptions o;
  o.n = 3;
  for (int level = 0; level < 2; ++level) {
    auto clf = PvlClassifier::Train(*data, level, o);
    REQUIRE(clf);
    auto cover = PvlCover::Build(*clf);
    if (!cover) continue;  // a Status is an acceptable answer; a crash is not
    SampleOptions so;
    so.count = 5;
    so.seed = 7;
    so.max_attempts = 100000;
    auto sampled = SampleExact(*cover, so);
    if (sampled && sampled->termination == SampleTermination::kCompleted) {
      CHECK(sampled->points.rows() == 5);
      CHECK(sampled->points.allFinite());
    }
  }
}

// ---- coincident voters (issue 19): the cover proves an empty region empty, and the
// grouped out test never marks a positive point "out" (the brute-force oracle above).

namespace {

// `per_level[l]` faces of level l at each of the 8 corners of the sweep's box.
PvlDataset Corners(const std::vector<int>& per_level) {
  PvlDataset ds;
  int faces_per_corner = 0;
  for (int c : per_level) faces_per_corner += c;
  ds.features.resize(8 * faces_per_corner, 3);
  int row = 0;
  for (int corner = 0; corner < 8; ++corner) {
    for (int level = 0; level < static_cast<int>(per_level.size()); ++level) {
      for (int j = 0; j < per_level[static_cast<std::size_t>(level)]; ++j, ++row) {
        char id[16];
        std::snprintf(id, sizeof id, "c%02d", row);
        ds.ids.push_back(id);
        ds.labels.push_back(level);
        ds.features.row(row) << (corner & 1 ? 16.0 : -8.0), (corner & 2 ? 0.52 : 0.34),
            (corner & 4 ? 0.24 : 0.0);
      }
    }
  }
  ds.num_levels = static_cast<int>(per_level.size());
  ds.scaling = *Scaling::Fit(ScalingMethod::kMinMax, ds.features);
  return ds;
}

TEST_CASE("coincident cover: 8 corners x 4 faces, one per level, is proved empty", "[sampler]") {
  // Every neighbourhood holds whole corners, each 1 vote of 4 witnesses: the vote fraction
  // is 0.25 < t = 0.3 everywhere.
  const PvlData data = *PvlData::Create(Corners({1, 1, 1, 1}));
  Rng rng = MakeRng(19);
  for (int level = 0; level < 4; ++level) {
    const PvlClassifier clf = *PvlClassifier::Train(data, level, PvlOptions{});
    // The oracle: no point of the domain is positive.
    for (int i = 0; i < 20000; ++i) {
      double x[3];
      for (double& v : x) v = Uniform01(rng);
      REQUIRE_FALSE(Oracle(clf, x));
    }
    const PvlCover cover = *PvlCover::Build(clf);
    INFO("level " << level << " r " << clf.params().r);
    CHECK(cover.stats().empty);
    SampleOptions so;
    so.count = 3;
    const SampleResult s = *SampleExact(cover, so);
    CHECK(s.termination == SampleTermination::kEmptyRegion);
    CHECK(s.proposals == 0);
  }
}

TEST_CASE("coincident cover: grouped out test stays exact where the region is not empty",
          "[sampler]") {
  Rng rng = MakeRng(7);
  SECTION("two positives of level 0 per corner: 2 of 5 >= 0.3") {
    const PvlData data = *PvlData::Create(Corners({2, 1, 1, 1}));
    const PvlClassifier clf = *PvlClassifier::Train(data, 0, PvlOptions{});
    const PvlCover cover = *PvlCover::Build(clf);
    REQUIRE_FALSE(cover.stats().empty);
    CheckCellsAgainstOracle(clf, cover, rng, 1000);
    SampleOptions so;
    so.count = 200;
    const SampleResult s = *SampleExact(cover, so);
    REQUIRE(s.termination == SampleTermination::kCompleted);
    for (Eigen::Index i = 0; i < s.scaled.rows(); ++i) {
      Eigen::VectorXd x = s.scaled.row(i).transpose();
      REQUIRE(Oracle(clf, x.data()));
    }
  }
  SECTION("the sweep with every face doubled") {
    PvlDataset ds = Sweep();
    PvlDataset twice = ds;
    twice.features.resize(128, 3);
    twice.features << ds.features, ds.features;
    for (int i = 0; i < 64; ++i) {
      twice.ids.push_back(ds.ids[static_cast<std::size_t>(i)] + "b");
      twice.labels.push_back(ds.labels[static_cast<std::size_t>(i)]);
    }
    const PvlData data = *PvlData::Create(twice);
    for (int level = 0; level < 4; ++level) {
      PvlOptions o;
      o.m = 16;
      const PvlClassifier clf = *PvlClassifier::Train(data, level, o);
      CoverOptions co;
      co.keep_out_cells = true;
      const PvlCover cover = *PvlCover::Build(clf, co);
      INFO("level " << level);
      REQUIRE_FALSE(cover.stats().empty);
      CheckCellsAgainstOracle(clf, cover, rng, 1000);
    }
  }
}

}  // namespace
