// smiled/acquisition.h: the rules against their formulas evaluated independently, the
// separated pick against brute force, and the sweep share's window bound.
#include "smiled/acquisition.h"

#include <cmath>
#include <limits>
#include <vector>

#include <catch2/catch.hpp>

namespace {

double Phi(double z) { return 0.5 * std::erfc(-z / std::sqrt(2.0)); }

}  // namespace

TEST_CASE("misclassification is 1 minus the largest level probability", "[acquisition]") {
  const std::vector<double> b = {2.5, 3.5, 4.8};
  for (double mu : {1.0, 2.4, 3.0, 3.5, 4.0, 6.5}) {
    for (double sd : {0.05, 0.3, 1.0, 3.0}) {
      const smiled::PerceptionPrediction p{mu, sd};
      const double p0 = Phi((b[0] - mu) / sd);
      const double p1 = Phi((b[1] - mu) / sd) - p0;
      const double p2 = Phi((b[2] - mu) / sd) - Phi((b[1] - mu) / sd);
      const double p3 = 1.0 - Phi((b[2] - mu) / sd);
      const double expected = 1.0 - std::max({p0, p1, p2, p3});
      CHECK(smiled::AcquisitionValue(p, b, smiled::AcquisitionRule::kMisclassification) ==
            Approx(expected).margin(1e-12));
    }
  }
  // Sure of a level: nothing to learn; on a boundary with no doubt about f, half is wrong.
  CHECK(smiled::AcquisitionValue({1.0, 1e-3}, b, smiled::AcquisitionRule::kMisclassification) <
        1e-12);
  CHECK(smiled::AcquisitionValue({3.5, 1e-6}, b, smiled::AcquisitionRule::kMisclassification) ==
        Approx(0.5).margin(1e-6));
}

TEST_CASE("straddle is 1.96 sd minus the distance to the nearest boundary", "[acquisition]") {
  const std::vector<double> b = {2.5, 3.5};
  CHECK(smiled::AcquisitionValue({3.3, 0.5}, b, smiled::AcquisitionRule::kStraddle) ==
        Approx(1.96 * 0.5 - 0.2));
  CHECK(smiled::AcquisitionValue({1.0, 0.1}, b, smiled::AcquisitionRule::kStraddle) ==
        Approx(0.196 - 1.5));
  CHECK(smiled::AcquisitionValue({1.0, 0.1}, {}, smiled::AcquisitionRule::kStraddle) ==
        Approx(0.196));
}

TEST_CASE("rule names round-trip and unknown ones name the field", "[acquisition]") {
  for (auto rule :
       {smiled::AcquisitionRule::kMisclassification, smiled::AcquisitionRule::kStraddle}) {
    auto parsed = smiled::ParseAcquisitionRule(smiled::AcquisitionRuleName(rule));
    REQUIRE(parsed);
    CHECK(*parsed == rule);
  }
  auto bad = smiled::ParseAcquisitionRule("entropy");
  REQUIRE_FALSE(bad);
  CHECK(bad.error().field() == "rule");
}

TEST_CASE("the rating value falls as 1/(n+1)", "[acquisition]") {
  CHECK(smiled::RatingValue(0.6, 0) == 0.6);
  CHECK(smiled::RatingValue(0.6, 5) == Approx(0.1));
  CHECK(smiled::RatingValue(0.6, -3) == 0.6);
}

TEST_CASE("candidates are in the unit box and deterministic per seed", "[acquisition]") {
  const Eigen::MatrixXd a = smiled::UnitBoxCandidates(500, 3, 7);
  const Eigen::MatrixXd b = smiled::UnitBoxCandidates(500, 3, 7);
  const Eigen::MatrixXd c = smiled::UnitBoxCandidates(500, 3, 8);
  CHECK(a == b);
  CHECK(a != c);
  CHECK(a.minCoeff() >= 0.0);
  CHECK(a.maxCoeff() < 1.0);
  // Roughly uniform: each coordinate's mean near 1/2 (sd of the mean 0.013).
  for (int k = 0; k < 3; ++k) CHECK(std::abs(a.col(k).mean() - 0.5) < 0.06);
}

TEST_CASE("BestSeparated matches brute force", "[acquisition]") {
  const Eigen::MatrixXd cand = smiled::UnitBoxCandidates(300, 3, 1);
  const Eigen::MatrixXd taken = smiled::UnitBoxCandidates(20, 3, 2);
  std::vector<double> values(300);
  for (int i = 0; i < 300; ++i) values[i] = std::sin(7.0 * cand(i, 0)) + cand(i, 1) * cand(i, 2);
  for (double min_d : {0.0, 0.05, 0.15, 0.3, 2.0}) {
    std::optional<Eigen::Index> want;
    for (Eigen::Index i = 0; i < cand.rows(); ++i) {
      bool far = true;
      for (Eigen::Index j = 0; j < taken.rows(); ++j) {
        if ((cand.row(i) - taken.row(j)).norm() < min_d) far = false;
      }
      if (far && (!want || values[i] > values[*want])) want = i;
    }
    const auto got = smiled::BestSeparated(cand, values, taken, min_d);
    CHECK(got == want);
    if (got) CHECK(smiled::NearestDistance(cand, *got, taken) >= min_d);
  }
  CHECK(smiled::NearestDistance(cand, 0, Eigen::MatrixXd(0, 3)) ==
        std::numeric_limits<double>::infinity());
}

TEST_CASE("sweep picks keep their share in every window", "[acquisition]") {
  for (double share : {0.0, 0.2, 0.25, 0.37, 1.0}) {
    for (double offset : {0.0, 0.31, 0.99}) {
      std::vector<int> sweep(400);
      for (int j = 0; j < 400; ++j) sweep[j] = smiled::IsSweepPick(j, share, offset) ? 1 : 0;
      for (int len : {1, 5, 13, 100}) {
        for (int start = 0; start + len <= 400; start += 7) {
          int count = 0;
          for (int j = start; j < start + len; ++j) count += sweep[j];
          CHECK(count >= static_cast<int>(std::floor(len * share)));
          CHECK(count <= static_cast<int>(std::ceil(len * share)));
        }
      }
    }
  }
}
