// The batched paths of smiled/region.h (issue 13: the retrain at 2,000 faces) against the
// plain ones as oracles: SdMany against Sd box by box and against Predict at points of each
// box, ProposeMany against ProposeOne from the same rng state, SampleRegion against a loop
// of ProposeOne calls, and EstimateRegion's precision against Contains' confidence at the
// points SampleRegion gives.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstring>
#include <memory>
#include <vector>

#include "region_fixture.h"
#include "smiled/region.h"

using namespace smiled;
using smiled::test::MakeSurvey;
using smiled::test::RegionSurvey;
using smiled::test::SurveyOptions;

namespace {

const RegionSurvey& Survey300() { return test::NoisySurvey300(); }

const RegionSurvey& Survey64() {
  static const RegionSurvey s = MakeSurvey();
  return s;
}

RegionCover Cover(const RegionSurvey& s, RegionKind kind, int level, double c) {
  auto cover = RegionCover::Build(test::LevelSpec(s, kind, level, c));
  REQUIRE(cover);
  return std::move(*cover);
}

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

}  // namespace

TEST_CASE("region batch: SdMany agrees with Sd per box and holds at points", "[region]") {
  for (const RegionSurvey* s : {&Survey64(), &Survey300()}) {
    const PosteriorBoxBounds pb(s->gp);
    Rng rng = MakeRng(5);
    // Boxes of every size down to 1/256, a degenerate (point) box and the whole domain.
    std::vector<double> boxes;
    const int count = 70;
    for (int t = 0; t < count; ++t) {
      const double size = t == 0 ? 1.0 : t == 1 ? 0.0 : std::pow(2.0, -static_cast<double>(t % 9));
      double lo[3], hi[3];
      for (int k = 0; k < 3; ++k) {
        lo[k] = UniformReal(rng, 0.0, 1.0 - size);
        hi[k] = lo[k] + size;
      }
      boxes.insert(boxes.end(), lo, lo + 3);
      boxes.insert(boxes.end(), hi, hi + 3);
    }
    std::vector<Interval> many(count);
    std::vector<double> centre_sd(count);
    pb.SdMany(count, boxes.data(), many.data(), centre_sd.data());
    for (int t = 0; t < count; ++t) {
      const double* lo = boxes.data() + 6 * t;
      const double* hi = lo + 3;
      double one_centre = 0.0;
      const Interval one = pb.Sd(lo, hi, &one_centre);
      INFO("faces " << s->gp->size() << " box " << t << " many [" << many[t].lo << ", "
                    << many[t].hi << "] one [" << one.lo << ", " << one.hi << "]");
      // The same bound up to the rounding of the solve order.
      const double tol = 1e-9 * s->gp->hyperparameters().signal_sd;
      CHECK(std::abs(many[t].lo - one.lo) <= tol);
      CHECK(std::abs(many[t].hi - one.hi) <= tol);
      double centre[3];
      for (int k = 0; k < 3; ++k) centre[k] = 0.5 * (lo[k] + hi[k]);
      CHECK(std::abs(centre_sd[t] - s->gp->Predict(centre).sd) <= tol);
      for (int p = 0; p < 40; ++p) {
        double x[3];
        for (int k = 0; k < 3; ++k) {
          x[k] = p < 8 ? ((p >> k) & 1 ? hi[k] : lo[k]) : UniformReal(rng, lo[k], hi[k]);
        }
        const double sd = s->gp->Predict(x).sd;
        REQUIRE(sd >= many[t].lo);
        REQUIRE(sd <= many[t].hi);
      }
    }
  }
}

TEST_CASE("region batch: ProposeMany makes ProposeOne's proposals and verdicts", "[region]") {
  struct Case {
    const RegionSurvey* s;
    RegionKind kind;
    int level;
    double c;
  };
  const std::vector<Case> cases = {
      {&Survey64(), RegionKind::kPvl, 1, 0.9},
      {&Survey64(), RegionKind::kPerception, 2, 0.5},
      {&Survey300(), RegionKind::kPvl, 1, 0.9},
      {&Survey300(), RegionKind::kPerception, 0, 0.9},
      {&Survey300(), RegionKind::kPerception, 3, 0.6},
      {&Survey300(), RegionKind::kPvl, 2, 0.0},
  };
  for (const Case& cs : cases) {
    const RegionCover cover = Cover(*cs.s, cs.kind, cs.level, cs.c);
    if (cover.stats().cover.empty) continue;
    for (std::size_t count : {std::size_t{0}, std::size_t{1}, std::size_t{3}, std::size_t{700}}) {
      Rng one = MakeRng(99, count), many = MakeRng(99, count);
      std::vector<double> points(3 * count);
      std::unique_ptr<bool[]> accepted(new bool[count + 1]);
      cover.ProposeMany(many, count, points.data(), accepted.get());
      int sd_tests = 0;
      for (std::size_t i = 0; i < count; ++i) {
        double x[3];
        const bool ok = cover.ProposeOne(one, x);
        INFO("faces " << cs.s->gp->size() << " level " << cs.level << " c " << cs.c << " proposal "
                      << i);
        for (int k = 0; k < 3; ++k) REQUIRE(SameBits(x[k], points[3 * i + k]));
        // The verdict is membership itself: the oracle is Contains.
        REQUIRE(accepted[i] == ok);
        REQUIRE(accepted[i] == cover.Contains(x));
        sd_tests += ok ? 1 : 0;
      }
      // The rng is left where count ProposeOne calls leave it.
      CHECK(one() == many());
      if (count == 700) CHECK(sd_tests > 0);
    }
  }
}

TEST_CASE("region batch: SampleRegion equals one proposal at a time", "[region]") {
  for (const RegionSurvey* s : {&Survey64(), &Survey300()}) {
    const RegionCover cover = Cover(*s, RegionKind::kPvl, 1, 0.9);
    REQUIRE_FALSE(cover.stats().cover.empty);
    for (std::size_t count : {std::size_t{1}, std::size_t{2}, std::size_t{257}, std::size_t{900}}) {
      for (std::size_t cap : {std::size_t{0}, count + 3}) {  // 0 = the default cap
        SampleOptions so;
        so.count = count;
        so.seed = 4242 + count;
        so.max_attempts = cap;
        auto res = SampleRegion(cover, so);
        REQUIRE(res);
        Rng rng = MakeRng(so.seed, so.stream);
        std::vector<double> want;
        std::size_t proposals = 0;
        const std::size_t limit = cap != 0 ? cap : 1'000'000 + 1000 * count;
        while (want.size() < 3 * count && proposals < limit) {
          double x[3];
          ++proposals;
          if (cover.ProposeOne(rng, x)) want.insert(want.end(), x, x + 3);
        }
        INFO("faces " << s->gp->size() << " count " << count << " cap " << cap);
        CHECK(res->proposals == proposals);
        REQUIRE(static_cast<std::size_t>(res->scaled.rows()) * 3 == want.size());
        CHECK(res->termination == (want.size() == 3 * count
                                       ? SampleTermination::kCompleted
                                       : SampleTermination::kAttemptCapReached));
        for (Eigen::Index i = 0; i < res->scaled.rows(); ++i) {
          for (int k = 0; k < 3; ++k) {
            REQUIRE(SameBits(res->scaled(i, k), want[3 * static_cast<std::size_t>(i) + k]));
          }
        }
      }
    }
  }
}

TEST_CASE("region batch: EstimateRegion is the mean of Contains' confidence", "[region]") {
  for (RegionKind kind : {RegionKind::kPvl, RegionKind::kPerception}) {
    for (double c : {0.0, 0.9}) {
      const RegionCover cover = Cover(Survey300(), kind, 1, c);
      if (cover.stats().cover.empty) continue;
      const std::size_t samples = 600;
      auto e = EstimateRegion(cover, samples, 17);
      REQUIRE(e);
      SampleOptions so;
      so.count = samples;
      so.seed = 17;
      so.max_attempts = kEstimateMaxProposalsPerSample * samples;
      auto drawn = SampleRegion(cover, so);
      REQUIRE(drawn);
      REQUIRE(e->samples == static_cast<std::size_t>(drawn->scaled.rows()));
      double sum = 0.0, sum2 = 0.0;
      for (Eigen::Index i = 0; i < drawn->scaled.rows(); ++i) {
        const Eigen::VectorXd x = drawn->scaled.row(i).transpose();
        double conf = 0.0;
        (void)cover.Contains(x.data(), &conf);
        if (c > 0.0) CHECK(conf >= c - 1e-12);
        sum += conf;
        sum2 += conf * conf;
      }
      const double n = static_cast<double>(e->samples);
      const double mean = sum / n;
      INFO("kind " << RegionKindName(kind) << " c " << c);
      CHECK(std::abs(e->precision - mean) <= 1e-12);
      const double se = std::sqrt(std::max(0.0, (sum2 - n * mean * mean) / (n - 1.0)) / n);
      CHECK(std::abs(e->precision_se - se) <= 1e-12);
    }
  }
}
