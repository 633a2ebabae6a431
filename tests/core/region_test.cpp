// Tests of smiled/region.h: certified bounds against dense brute force, the exact region
// sampler against naive box rejection (KS per marginal, energy distance), acceptance,
// determinism, empty regions, EstimateRegion and validation (DESIGN §11).
#include <catch2/catch.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "region_fixture.h"
#include "smiled/region.h"

using namespace smiled;
using smiled::test::MakeSurvey;
using smiled::test::RegionSurvey;
using smiled::test::SurveyOptions;

namespace {

const RegionSurvey& Survey64() {
  static const RegionSurvey s = MakeSurvey();
  return s;
}

std::shared_ptr<const PvlClassifier> Classifier(const RegionSurvey& s, int level) {
  return std::make_shared<const PvlClassifier>(*PvlClassifier::Train(*s.data, level, {}));
}

RegionSpec Spec(const RegionSurvey& s, RegionKind kind, int level, double c) {
  RegionSpec spec;
  spec.kind = kind;
  spec.classifier = Classifier(s, level);
  spec.perception = s.gp;
  spec.boundaries = s.boundaries;
  spec.level = level;
  spec.min_confidence = c;
  return spec;
}

// Two-sample Kolmogorov–Smirnov p-value (asymptotic Kolmogorov distribution).
double KsP(std::vector<double> a, std::vector<double> b) {
  std::sort(a.begin(), a.end());
  std::sort(b.begin(), b.end());
  const double na = static_cast<double>(a.size()), nb = static_cast<double>(b.size());
  std::size_t i = 0, j = 0;
  double dmax = 0.0;
  while (i < a.size() && j < b.size()) {
    const double v = std::min(a[i], b[j]);
    while (i < a.size() && a[i] <= v) ++i;
    while (j < b.size() && b[j] <= v) ++j;
    dmax = std::max(dmax, std::abs(static_cast<double>(i) / na - static_cast<double>(j) / nb));
  }
  const double ne = na * nb / (na + nb);
  const double lambda = (std::sqrt(ne) + 0.12 + 0.11 / std::sqrt(ne)) * dmax;
  double p = 0.0;
  for (int k = 1; k <= 100; ++k) {
    p += 2.0 * ((k % 2) ? 1.0 : -1.0) * std::exp(-2.0 * k * k * lambda * lambda);
  }
  return std::clamp(p, 0.0, 1.0);
}

std::vector<double> Column(const Eigen::MatrixXd& m, int k) {
  return std::vector<double>(m.col(k).data(), m.col(k).data() + m.rows());
}

// Energy-distance two-sample test (Székely & Rizzo) on the first `n` rows of each sample,
// with `perms` random relabellings; returns the permutation p-value.
double EnergyP(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, int n, int perms,
               std::uint64_t seed) {
  const int total = 2 * n;
  std::vector<double> dist(static_cast<std::size_t>(total * total));
  auto row = [&](int i) { return i < n ? a.row(i) : b.row(i - n); };
  for (int i = 0; i < total; ++i) {
    for (int j = 0; j < total; ++j) {
      dist[static_cast<std::size_t>(i * total + j)] = (row(i) - row(j)).norm();
    }
  }
  std::vector<int> label(static_cast<std::size_t>(total));
  for (int i = 0; i < total; ++i) label[static_cast<std::size_t>(i)] = i < n ? 0 : 1;
  auto stat = [&]() {
    double xy = 0, xx = 0, yy = 0;
    for (int i = 0; i < total; ++i) {
      for (int j = 0; j < total; ++j) {
        const double d = dist[static_cast<std::size_t>(i * total + j)];
        const int li = label[static_cast<std::size_t>(i)], lj = label[static_cast<std::size_t>(j)];
        (li != lj ? xy : li == 0 ? xx : yy) += d;
      }
    }
    const double nn = static_cast<double>(n) * n;
    return xy / nn - xx / nn - yy / nn;  // = 2E|X−Y| − E|X−X'| − E|Y−Y'| (xy counts both)
  };
  const double observed = stat();
  Rng rng = MakeRng(seed);
  int above = 0;
  for (int p = 0; p < perms; ++p) {
    for (int i = total - 1; i > 0; --i) {
      const auto j = static_cast<int>(UniformIndex(rng, static_cast<std::uint64_t>(i + 1)));
      std::swap(label[static_cast<std::size_t>(i)], label[static_cast<std::size_t>(j)]);
    }
    above += stat() >= observed ? 1 : 0;
  }
  return (1.0 + above) / (1.0 + perms);
}

bool Same(const Eigen::MatrixXd& x, const Eigen::MatrixXd& y) {
  return x.rows() == y.rows() && x.cols() == y.cols() &&
         std::memcmp(x.data(), y.data(), sizeof(double) * static_cast<std::size_t>(x.size())) == 0;
}

}  // namespace

TEST_CASE("region: confidence bounds hold against a dense grid", "[region]") {
  const std::vector<double> bounds = {1.5, 2.5, 3.5};
  Rng rng = MakeRng(3);
  int cases = 0;
  for (int t = 0; t < 400; ++t) {
    const double m0 = UniformReal(rng, 0.0, 5.0), mw = UniformReal(rng, 0.0, 1.5) * (t % 4 != 0);
    const double s0 = (t % 5 == 0) ? 0.0 : UniformReal(rng, 0.0, 1.0);
    const double sw = UniformReal(rng, 0.0, 1.0) * (t % 3 != 0);
    const Interval mean{m0, m0 + mw}, sd{s0, s0 + sw};
    for (int level = 0; level <= 3; ++level) {
      const Interval b = BoundLevelConfidence(mean, sd, bounds, level);
      double lo = 1.0, hi = 0.0;
      for (int i = 0; i <= 60; ++i) {
        for (int j = 0; j <= 60; ++j) {
          const double mu = mean.lo + (mean.hi - mean.lo) * i / 60.0;
          const double s = sd.lo + (sd.hi - sd.lo) * j / 60.0;
          const double c = LevelConfidence({mu, s}, bounds, level);
          lo = std::min(lo, c);
          hi = std::max(hi, c);
        }
      }
      INFO("mean [" << mean.lo << ", " << mean.hi << "] sd [" << sd.lo << ", " << sd.hi
                    << "] level " << level << " bound [" << b.lo << ", " << b.hi << "] grid [" << lo
                    << ", " << hi << "]");
      REQUIRE(b.lo <= lo);
      REQUIRE(b.hi >= hi);
      // Not vacuous: the bounds are attained up to the grid's resolution.
      CHECK(b.hi - hi < 0.05);
      CHECK(lo - b.lo < 0.05);
      ++cases;
    }
  }
  CHECK(cases == 1600);
  // The μ bands: inside `in` every σ of the interval gives confidence ≥ c, beyond `out` none.
  int decided = 0;
  for (int t = 0; t < 300; ++t) {
    const double m0 = UniformReal(rng, 0.0, 4.0), mw = UniformReal(rng, 0.05, 2.0);
    const double s0 = (t % 5 == 0) ? 0.0 : UniformReal(rng, 0.0, 0.5);
    const Interval range{m0, m0 + mw}, sd{s0, s0 + UniformReal(rng, 0.0, 0.3)};
    const double c = t % 2 ? 0.9 : 0.5;
    for (int level = 0; level <= 3; ++level) {
      const MeanBands bands = ConfidenceBands(range, sd, bounds, level, c);
      for (int i = 0; i <= 200; ++i) {
        const double mu = range.lo + (range.hi - range.lo) * i / 200.0;
        const bool in = mu >= bands.in.lo && mu <= bands.in.hi;
        const bool out = mu <= bands.out.lo || mu >= bands.out.hi;
        int wrong = (in && out) ? 1 : 0;
        decided += (in || out) ? 1 : 0;
        for (int j = 0; j <= 40 && (in || out); ++j) {
          const double s = sd.lo + (sd.hi - sd.lo) * j / 40.0;
          const double conf = LevelConfidence({mu, s}, bounds, level);
          wrong += (in && conf < c) || (out && conf >= c) ? 1 : 0;
        }
        if (wrong != 0) {
          INFO("range [" << range.lo << ", " << range.hi << "] sd [" << sd.lo << ", " << sd.hi
                         << "] level " << level << " c " << c << " mu " << mu);
          REQUIRE(wrong == 0);
        }
      }
    }
  }
  CHECK(decided > 300 * 4 * 201 / 2);  // most of the μ range is decided
  // One level: confidence 1 everywhere.
  const Interval one = BoundLevelConfidence({0, 1}, {0, 1}, {}, 0);
  CHECK(one.lo == 1.0);
  CHECK(one.hi == 1.0);
}

TEST_CASE("region: posterior bounds over boxes hold against dense brute force", "[region]") {
  SurveyOptions o300;
  o300.faces = 300;
  o300.se = 0.2;
  o300.length_scale = 0.3;
  const RegionSurvey s300 = MakeSurvey(o300);
  for (const RegionSurvey* s : {&Survey64(), &s300}) {
    const PosteriorBoxBounds pb(s->gp);
    CHECK(pb.mean_rkhs_norm() > 0.0);
    Rng rng = MakeRng(11);
    for (int t = 0; t < 120; ++t) {
      const double size = std::pow(2.0, -static_cast<double>(t % 8));  // 1 .. 1/128
      double lo[3], hi[3];
      for (int k = 0; k < 3; ++k) {
        lo[k] = UniformReal(rng, 0.0, 1.0 - size);
        hi[k] = lo[k] + size;
      }
      const Interval mean = pb.Mean(lo, hi), sd = pb.Sd(lo, hi);
      INFO("faces " << s->gp->size() << " box size " << size << " mean [" << mean.lo << ", "
                    << mean.hi << "] sd [" << sd.lo << ", " << sd.hi << "]");
      REQUIRE(mean.lo <= mean.hi);
      REQUIRE(sd.lo <= sd.hi);
      Interval conf[4];
      for (int level = 0; level < 4; ++level) {
        conf[level] = BoundLevelConfidence(mean, sd, s->boundaries, level);
      }
      for (int p = 0; p < 300; ++p) {
        double x[3];
        for (int k = 0; k < 3; ++k) {
          // Corners and faces of the box too, where bounds are tightest.
          x[k] = p < 8 ? ((p >> k) & 1 ? hi[k] : lo[k]) : UniformReal(rng, lo[k], hi[k]);
        }
        const PerceptionPrediction pr = s->gp->Predict(x);
        const double mu = s->gp->PredictMean(x);
        REQUIRE(mu >= mean.lo);
        REQUIRE(mu <= mean.hi);
        REQUIRE(pr.mean >= mean.lo);
        REQUIRE(pr.mean <= mean.hi);
        REQUIRE(pr.sd >= sd.lo);
        REQUIRE(pr.sd <= sd.hi);
        for (int level = 0; level < 4; ++level) {
          const double c = LevelConfidence({mu, pr.sd}, s->boundaries, level);
          REQUIRE(c >= conf[level].lo);
          REQUIRE(c <= conf[level].hi);
        }
      }
      if (size <= 1.0 / 64) {
        // Small boxes give useful bounds (the sd interval narrows with the box).
        CHECK(sd.hi - sd.lo < 0.2 * s->gp->hyperparameters().signal_sd);
      }
    }
  }
}

TEST_CASE("region: samples match naive box rejection (KS per marginal, energy)", "[region]") {
  // Each case fails when a marginal's two-sample KS p-value is below 1e-3, or the energy
  // test's permutation p-value (199 relabellings of 400 + 400 points) is below 0.01. Seeds
  // are fixed, so the outcome is deterministic; the power check below shows both tests
  // reject the cover's proposals without the point test.
  const RegionSurvey& s = Survey64();
  struct Case {
    RegionKind kind;
    int level;
    double c;
  };
  const Case cases[] = {{RegionKind::kPvl, 0, 0.9},        {RegionKind::kPvl, 1, 0.9},
                        {RegionKind::kPvl, 2, 0.5},        {RegionKind::kPvl, 3, 0.9},
                        {RegionKind::kPerception, 0, 0.9}, {RegionKind::kPerception, 1, 0.9},
                        {RegionKind::kPerception, 2, 0.9}, {RegionKind::kPerception, 3, 0.5}};
  const std::size_t count = 4000;
  int index = 0;
  for (const Case& cs : cases) {
    ++index;
    const RegionCover cover = *RegionCover::Build(Spec(s, cs.kind, cs.level, cs.c));
    REQUIRE_FALSE(cover.stats().cover.empty);
    SampleOptions so;
    so.count = count;
    so.seed = 100 + static_cast<std::uint64_t>(index);
    const SampleResult fast = *SampleRegion(cover, so);
    so.seed = 200 + static_cast<std::uint64_t>(index);
    const SampleResult naive = *SampleRegionNaive(cover, so);
    REQUIRE(fast.termination == SampleTermination::kCompleted);
    REQUIRE(naive.termination == SampleTermination::kCompleted);
    INFO("kind " << RegionKindName(cs.kind) << " level " << cs.level << " c " << cs.c
                 << " acceptance " << fast.acceptance_rate << " naive " << naive.acceptance_rate
                 << " cells " << cover.stats().cover.in_cells << "+"
                 << cover.stats().cover.boundary_cells);
    for (int k = 0; k < 3; ++k) {
      const double p = KsP(Column(fast.scaled, k), Column(naive.scaled, k));
      INFO("marginal " << k << " KS p " << p);
      CHECK(p > 1e-3);
    }
    const double pe = EnergyP(fast.scaled, naive.scaled, 400, 199, 7);
    INFO("energy p " << pe);
    CHECK(pe >= 0.01);
    for (Eigen::Index i = 0; i < fast.scaled.rows(); ++i) {
      Eigen::VectorXd x = fast.scaled.row(i).transpose();
      REQUIRE(cover.Contains(x.data()));
    }
  }
  // Power: the proposals alone (boundary cells accepted unconditionally) of a coarse cover
  // are rejected.
  CoverOptions coarse;
  coarse.min_depth = 1;
  coarse.min_acceptance = 0.05;
  coarse.target_acceptance = 0.05;
  const RegionCover cover = *RegionCover::Build(Spec(s, RegionKind::kPerception, 2, 0.9), coarse);
  INFO("coarse cover estimate " << cover.stats().cover.acceptance_estimate);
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
  const SampleResult naive = *SampleRegionNaive(cover, so);
  double pmin = 1.0;
  for (int k = 0; k < 3; ++k) {
    pmin = std::min(pmin, KsP(Column(proposals, k), Column(naive.scaled, k)));
  }
  CHECK(pmin < 1e-3);
  CHECK(EnergyP(proposals, naive.scaled, 400, 199, 7) < 0.01);
}

TEST_CASE("region: acceptance >= 0.5 for both kinds at c = 0.9 and 0.5", "[region]") {
  const RegionSurvey& s = Survey64();
  for (RegionKind kind : {RegionKind::kPvl, RegionKind::kPerception}) {
    for (double c : {0.9, 0.5}) {
      for (int level = 0; level < 4; ++level) {
        const RegionCover cover = *RegionCover::Build(Spec(s, kind, level, c));
        INFO("kind " << RegionKindName(kind) << " c " << c << " level " << level << " cells "
                     << cover.stats().cover.in_cells << "+" << cover.stats().cover.boundary_cells
                     << " estimate " << cover.stats().cover.acceptance_estimate << " build ms "
                     << cover.stats().cover.build_seconds * 1e3);
        if (cover.stats().cover.empty) {
          CHECK(kind == RegionKind::kPvl);  // perception regions of this survey are not empty
          continue;
        }
        SampleOptions so;
        so.count = 20000;
        so.seed = 9;
        const SampleResult r = *SampleRegion(cover, so);
        CHECK(r.termination == SampleTermination::kCompleted);
        CHECK(r.acceptance_rate >= 0.5);
        CHECK(cover.stats().cover.target_met);
      }
    }
  }
}

TEST_CASE("region: same spec and seed give byte-identical points", "[region]") {
  const RegionSurvey& s = Survey64();
  for (RegionKind kind : {RegionKind::kPvl, RegionKind::kPerception}) {
    const RegionCover a = *RegionCover::Build(Spec(s, kind, 3, 0.9));
    const RegionCover b = *RegionCover::Build(Spec(s, kind, 3, 0.9));
    SampleOptions so;
    so.count = 2000;
    so.seed = 42;
    const SampleResult x = *SampleRegion(a, so);
    CHECK(Same(x.points, SampleRegion(a, so)->points));
    CHECK(Same(x.scaled, SampleRegion(b, so)->scaled));
    CHECK(Same(SampleRegionNaive(a, so)->scaled, SampleRegionNaive(b, so)->scaled));
    so.seed = 43;
    CHECK_FALSE(Same(x.scaled, SampleRegion(a, so)->scaled));
    so.seed = 42;
    so.stream = 1;
    CHECK_FALSE(Same(x.scaled, SampleRegion(a, so)->scaled));
  }
}

TEST_CASE("region: Contains is PVL and confidence >= c, and reports the confidence", "[region]") {
  const RegionSurvey& s = Survey64();
  Rng rng = MakeRng(5);
  for (RegionKind kind : {RegionKind::kPvl, RegionKind::kPerception}) {
    for (int level = 0; level < 4; ++level) {
      const RegionCover cover = *RegionCover::Build(Spec(s, kind, level, 0.8));
      const PvlClassifier& clf = *cover.spec().classifier;
      int inside = 0;
      for (int i = 0; i < 500; ++i) {
        double x[3] = {Uniform01(rng), Uniform01(rng), Uniform01(rng)};
        const bool pvl = kind == RegionKind::kPerception || clf.Predict(x);
        const double conf = LevelConfidence(s.gp->Predict(x), s.boundaries, level);
        const bool truth = pvl && conf >= 0.8;
        double reported = -1.0;
        REQUIRE(cover.Contains(x) == truth);
        REQUIRE(cover.Contains(x, &reported) == truth);
        if (pvl) {
          CHECK(std::abs(reported - conf) < 1e-12);
        }
        inside += truth ? 1 : 0;
      }
      CHECK(inside > 0);
    }
  }
  // Points come back in raw units through the classifier's scaling.
  const RegionCover cover = *RegionCover::Build(Spec(s, RegionKind::kPvl, 3, 0.9));
  SampleOptions so;
  so.count = 200;
  const SampleResult r = *SampleRegion(cover, so);
  CHECK((s.data->scaling().InverseRows(r.scaled) - r.points).cwiseAbs().maxCoeff() == 0.0);
}

TEST_CASE("region: c = 0 covers the whole domain (perception) or PVL's region (pvl)", "[region]") {
  const RegionSurvey& s = Survey64();
  const RegionCover all = *RegionCover::Build(Spec(s, RegionKind::kPerception, 1, 0.0));
  CHECK(all.stats().cover.in_volume_fraction == 1.0);
  CHECK(all.stats().cover.boundary_cells == 0);
  SampleOptions so;
  so.count = 1000;
  CHECK(SampleRegion(all, so)->acceptance_rate == 1.0);
  const RegionCover pvl = *RegionCover::Build(Spec(s, RegionKind::kPvl, 1, 0.0));
  const SampleResult r = *SampleRegion(pvl, so);
  CHECK(r.acceptance_rate >= 0.5);
  for (Eigen::Index i = 0; i < r.scaled.rows(); ++i) {
    Eigen::VectorXd x = r.scaled.row(i).transpose();
    REQUIRE(pvl.spec().classifier->Predict(x));
  }
}

TEST_CASE("region: an empty region is proved quickly and reported", "[region]") {
  const RegionSurvey& s = Survey64();
  // A level without support: its interval lies far above every rating.
  RegionSpec spec = Spec(s, RegionKind::kPerception, 3, 0.9);
  spec.boundaries = {s.boundaries[0], s.boundaries[1], 100.0};
  auto t0 = std::chrono::steady_clock::now();
  const RegionCover none = *RegionCover::Build(spec);
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  CHECK(none.stats().cover.empty);
  CHECK(ms < 200.0);
  SampleOptions so;
  so.count = 10;
  const SampleResult r = *SampleRegion(none, so);
  CHECK(r.termination == SampleTermination::kEmptyRegion);
  CHECK(r.proposals == 0);
  CHECK(r.points.rows() == 0);
  for (const char* part :
       {"level 3", "region=perception", "min_confidence=0.9", "best confidence"}) {
    CHECK(r.message.find(part) != std::string::npos);
  }
  CHECK(none.stats().best_confidence < 1e-6);
  so.max_attempts = 5000;
  CHECK(SampleRegionNaive(none, so)->termination == SampleTermination::kAttemptCapReached);
  CHECK(EstimateRegion(none, 100, 1)->samples == 0);
  CHECK(std::isnan(EstimateRegion(none, 100, 1)->precision));

  // c close to 1 under a very uncertain model: σ never gets small enough anywhere.
  SurveyOptions noisy;
  noisy.se = 3.0;
  const RegionSurvey vague = MakeSurvey(noisy);
  t0 = std::chrono::steady_clock::now();
  const RegionCover unsure = *RegionCover::Build(Spec(vague, RegionKind::kPvl, 1, 0.9));
  CHECK(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() <
        500.0);
  CHECK(unsure.stats().cover.empty);
  CHECK(unsure.stats().best_confidence > 0.0);
  CHECK(unsure.stats().best_confidence < 0.9);
  const SampleResult u = *SampleRegion(unsure, so);
  CHECK(u.termination == SampleTermination::kEmptyRegion);
  CHECK(u.message.find("level 1") != std::string::npos);
  CHECK(u.message.find("region=pvl") != std::string::npos);
}

TEST_CASE("region: EstimateRegion gives mean confidence, its se and variety", "[region]") {
  const RegionSurvey& s = Survey64();
  const RegionCover cover = *RegionCover::Build(Spec(s, RegionKind::kPerception, 1, 0.9));
  const RegionEstimate e = *EstimateRegion(cover, 2000, 4);
  CHECK(e.samples == 2000);
  CHECK(e.precision >= 0.9);  // every point of the region has confidence >= c
  CHECK(e.precision <= 1.0);
  CHECK(e.precision_se > 0.0);
  CHECK(e.precision_se < 0.01);
  CHECK(e.variety > 0.0);
  CHECK(e.variety < 1.0 / 12.0 + 1e-9 + 0.01);  // at most the unit cube's variance (+ noise)
  // The same numbers by hand from the same points.
  SampleOptions so;
  so.count = 2000;
  so.seed = 4;
  const SampleResult r = *SampleRegion(cover, so);
  double sum = 0.0;
  for (Eigen::Index i = 0; i < r.scaled.rows(); ++i) {
    Eigen::VectorXd x = r.scaled.row(i).transpose();
    sum += LevelConfidence(s.gp->Predict(x.data()), s.boundaries, 1);
  }
  CHECK(std::abs(sum / 2000.0 - e.precision) < 1e-12);
  const Eigen::RowVectorXd mean = r.scaled.colwise().mean();
  const double variety =
      ((r.scaled.rowwise() - mean).array().square().colwise().sum() / 1999.0).mean();
  CHECK(std::abs(variety - e.variety) < 1e-12);
  CHECK(EstimateRegion(cover, 1, 4).error().field() == "samples");
}

TEST_CASE("region: specs and options are validated", "[region]") {
  const RegionSurvey& s = Survey64();
  auto field = [](const RegionSpec& spec) {
    auto r = RegionCover::Build(spec);
    return r ? std::string() : r.error().field();
  };
  RegionSpec spec = Spec(s, RegionKind::kPvl, 0, 0.5);
  CHECK(field(spec).empty());
  spec.min_confidence = 1.0;
  CHECK(field(spec) == "min_confidence");
  spec.min_confidence = -0.1;
  CHECK(field(spec) == "min_confidence");
  spec.min_confidence = std::nan("");
  CHECK(field(spec) == "min_confidence");
  spec = Spec(s, RegionKind::kPvl, 0, 0.5);
  spec.level = 4;
  CHECK(field(spec) == "level");
  spec.level = 2;  // not the classifier's level
  CHECK(field(spec) == "level");
  spec = Spec(s, RegionKind::kPvl, 0, 0.5);
  spec.classifier = nullptr;
  CHECK(field(spec) == "classifier");
  spec.kind = RegionKind::kPerception;
  CHECK(field(spec) == "domain_lower");  // no classifier, no domain
  spec.domain_lower = Eigen::VectorXd::Zero(3);
  spec.domain_upper = Eigen::VectorXd::Ones(3);
  CHECK(field(spec).empty());
  spec.domain_upper = Eigen::VectorXd::Ones(2);
  CHECK(field(spec) == "domain_upper");
  spec.domain_upper = -Eigen::VectorXd::Ones(3);
  CHECK(field(spec) == "domain_upper");
  spec = Spec(s, RegionKind::kPvl, 0, 0.5);
  spec.perception = nullptr;
  CHECK(field(spec) == "perception");
  spec = Spec(s, RegionKind::kPvl, 0, 0.5);
  spec.boundaries = {2.0, 1.0, 3.0};
  CHECK(field(spec) == "boundaries");
  CoverOptions co;
  co.max_depth = 99;
  CHECK(RegionCover::Build(Spec(s, RegionKind::kPvl, 0, 0.5), co).error().field() == "max_depth");
  SampleOptions so;
  so.count = 200'000'000;
  const RegionCover cover = *RegionCover::Build(Spec(s, RegionKind::kPvl, 0, 0.5));
  CHECK(SampleRegion(cover, so).error().field() == "count");
  CHECK(SampleRegionNaive(cover, so).error().field() == "count");
  CHECK(RegionKindFromName("pvl") == RegionKind::kPvl);
  CHECK(RegionKindFromName("perception") == RegionKind::kPerception);
  CHECK_FALSE(RegionKindFromName("PVL"));
  CHECK(RegionKindName(RegionKind::kPerception) == "perception");
}

TEST_CASE("region: a perception region without a classifier samples in scaled units", "[region]") {
  const RegionSurvey& s = Survey64();
  RegionSpec spec = Spec(s, RegionKind::kPerception, 2, 0.9);
  spec.classifier = nullptr;
  spec.domain_lower = Eigen::VectorXd::Constant(3, 0.25);
  spec.domain_upper = Eigen::VectorXd::Constant(3, 0.75);
  const RegionCover cover = *RegionCover::Build(spec);
  SampleOptions so;
  so.count = 500;
  const SampleResult r = *SampleRegion(cover, so);
  if (cover.stats().cover.empty) {
    CHECK(r.termination == SampleTermination::kEmptyRegion);
    return;
  }
  CHECK(Same(r.points, r.scaled));
  CHECK(r.scaled.minCoeff() >= 0.25);
  CHECK(r.scaled.maxCoeff() <= 0.75);
}

TEST_CASE("region: a cancelled build stops at the next batch; never cancelled changes nothing",
          "[region]") {
  const RegionSurvey& s = Survey64();
  for (RegionKind kind : {RegionKind::kPvl, RegionKind::kPerception}) {
    INFO("kind " << static_cast<int>(kind));
    const RegionCover plain = *RegionCover::Build(Spec(s, kind, 2, 0.9));
    int asked = 0;
    const RegionCover watched = *RegionCover::Build(Spec(s, kind, 2, 0.9), {}, [&asked] {
      ++asked;
      return false;
    });
    CHECK(asked > 1);  // asked at every depth (and σ batch), not once
    CHECK(watched.stats().cover.in_cells == plain.stats().cover.in_cells);
    CHECK(watched.stats().cover.boundary_cells == plain.stats().cover.boundary_cells);
    CHECK(watched.stats().best_confidence == plain.stats().best_confidence);
    SampleOptions so;
    so.count = 500;
    so.seed = 7;
    CHECK(Same(SampleRegion(watched, so)->scaled, SampleRegion(plain, so)->scaled));
    // Cancelled at the first, a middle and the last of the points it is asked at: always an
    // error, never a cover.
    for (const int stop_at : {1, 2, asked / 3, (2 * asked) / 3, asked}) {
      int calls = 0;
      const auto cut =
          RegionCover::Build(Spec(s, kind, 2, 0.9), {}, [&] { return ++calls >= stop_at; });
      INFO("cancelled at ask " << stop_at);
      REQUIRE_FALSE(cut.has_value());
      CHECK(cut.error().code() == StatusCode::kUnavailable);
      CHECK(cut.error().message().find("cancelled") != std::string::npos);
      CHECK(calls == stop_at);  // no ask after the one that said stop
    }
  }
}
