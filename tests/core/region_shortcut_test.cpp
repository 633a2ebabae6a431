// ConfidenceShortcut of smiled/region.h (issue 19 §3): σ_S(x), the sd given only the nearest
// faces, against the full posterior's σ(x) from Predict (the oracle), and the points it
// decides as confidence 1.0 against the full computation.
#include <catch2/catch.hpp>

#include <cmath>
#include <memory>
#include <vector>

#include "region_fixture.h"
#include "smiled/random.h"
#include "smiled/region.h"

using namespace smiled;
using smiled::test::RegionSurvey;

namespace {

// `count` points uniform in the scaled domain of the survey's data, one per row.
Eigen::MatrixXd RandomPoints(const RegionSurvey& s, int count, std::uint64_t seed) {
  const Eigen::VectorXd lo = s.data->domain_lower(), hi = s.data->domain_upper();
  Rng rng = MakeRng(seed, 3);
  Eigen::MatrixXd x(count, lo.size());
  for (int i = 0; i < count; ++i) {
    for (Eigen::Index k = 0; k < lo.size(); ++k) x(i, k) = UniformReal(rng, lo(k), hi(k));
  }
  return x;
}

}  // namespace

TEST_CASE("region_shortcut: the sd given the nearest faces is never below the full sd",
          "[region]") {
  const RegionSurvey& s = test::NoisySurvey300();
  const Eigen::MatrixXd x = RandomPoints(s, 400, 5);
  for (const int k : {1, 4, 16, 32, 100, 299}) {
    ConfidenceShortcut shortcut(s.gp, s.boundaries, 1, k);
    double worst = 1e300;  // smallest σ_S / σ seen
    for (Eigen::Index i = 0; i < x.rows(); ++i) {
      const Eigen::VectorXd p = x.row(i).transpose();
      const double sd = s.gp->Predict(p.data()).sd;
      const double sd_s = shortcut.SubsetSd(p.data());
      REQUIRE(std::isfinite(sd_s));
      worst = std::min(worst, sd_s / sd);
    }
    INFO("neighbours " << k << ": smallest sd_S / sd " << worst);
    CHECK(worst >= 1.0 - 1e-9);
  }
  // With every face in S it is the full posterior's sd (same kernel and noise terms).
  ConfidenceShortcut all(s.gp, s.boundaries, 1, s.gp->size());
  for (Eigen::Index i = 0; i < 50; ++i) {
    const Eigen::VectorXd p = x.row(i).transpose();
    CHECK(std::abs(all.SubsetSd(p.data()) - s.gp->Predict(p.data()).sd) < 1e-9);
  }
}

// 2,000 faces: σ ≈ 0.06–0.1 there, so the open-ended levels 0 and 3 have many points of
// confidence exactly 1.0 (the middle levels, about 0.7 wide, have none: z ≤ ~4).
TEST_CASE("region_shortcut: every point decided has full confidence 1.0, and many are decided",
          "[region]") {
  test::SurveyOptions so;
  so.faces = 2000;
  so.se = 0.2;
  so.length_scale = 0.3;
  const RegionSurvey s = test::MakeSurvey(so);
  const Eigen::MatrixXd x = RandomPoints(s, 3000, 9);
  Eigen::VectorXd mu, sd;  // the full computation PvlRegionEstimator uses without the shortcut
  s.gp->PredictBatch(x, &mu, &sd);
  for (int level = 0; level <= static_cast<int>(s.boundaries.size()); ++level) {
    ConfidenceShortcut shortcut(s.gp, s.boundaries, level);
    int decided = 0, one = 0, near_one = 0;
    for (Eigen::Index i = 0; i < x.rows(); ++i) {
      const Eigen::VectorXd p = x.row(i).transpose();
      const double conf = LevelConfidence(PerceptionPrediction{mu(i), sd(i)}, s.boundaries, level);
      one += conf == 1.0 ? 1 : 0;
      near_one += conf > 0.999 && conf < 1.0 ? 1 : 0;
      if (shortcut.IsOne(p.data())) {
        ++decided;
        INFO("level " << level << ", point " << i << ": full confidence " << conf);
        REQUIRE(conf == 1.0);
        REQUIRE(LevelConfidence(s.gp->Predict(p.data()), s.boundaries, level) == 1.0);
      }
    }
    INFO("level " << level << ": decided " << decided << " of " << one << " points of confidence "
                  << "1.0; " << near_one << " points in (0.999, 1)");
    CHECK(near_one > 0);  // points a looser bound would wrongly decide exist
    if (level == 0 || level == 3) {
      CHECK(decided >= one / 3);
      CHECK(one > 50);
    }
  }
}
