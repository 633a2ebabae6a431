// PvlRegionEstimator of smiled/region.h (issue 19 §3: the trade-off curve's estimated
// precision per m) against independent oracles: each estimate against the mean confidence
// over many naive box-rejection points of the same PVL region (the distribution it must
// have, whatever points it reuses), its first estimate against the points SampleExact
// draws, and its reuse, determinism and empty regions.
#include <catch2/catch.hpp>

#include <cmath>
#include <memory>
#include <vector>

#include "region_fixture.h"
#include "smiled/region.h"

using namespace smiled;
using smiled::test::RegionSurvey;

namespace {

// About 75 positives per level: the region of m = 75 is about 10 times that of m = 30 (and
// m = 4's is too small for naive rejection to find).
const RegionSurvey& Survey300() { return test::NoisySurvey300(); }

std::shared_ptr<const PvlClassifier> Classifier(const RegionSurvey& s, int level, int m) {
  PvlOptions o;
  o.m = m;
  return std::make_shared<const PvlClassifier>(*PvlClassifier::Train(*s.data, level, o));
}

struct Reference {
  double precision = 0.0;
  double se = 0.0;
  double variety = 0.0;
};

// The oracle: `count` points of naive box rejection over the classifier's PVL region, the
// mean of their confidence (each from Predict at the point) and their variety.
Reference Naive(const RegionSurvey& s, const PvlClassifier& classifier, int level,
                std::size_t count) {
  SampleOptions so;
  so.count = count;
  so.seed = 99;
  so.max_attempts = 2'000'000;
  const SampleResult r = *SampleNaive(classifier, so);
  INFO("naive: " << r.scaled.rows() << " accepted of " << r.proposals);
  REQUIRE(r.termination == SampleTermination::kCompleted);
  const double n = static_cast<double>(r.scaled.rows());
  double sum = 0.0, sum2 = 0.0;
  for (Eigen::Index i = 0; i < r.scaled.rows(); ++i) {
    const Eigen::VectorXd x = r.scaled.row(i).transpose();
    const double c = LevelConfidence(s.gp->Predict(x.data()), s.boundaries, level);
    sum += c;
    sum2 += c * c;
  }
  Reference ref;
  ref.precision = sum / n;
  ref.se = std::sqrt(std::max(0.0, (sum2 / n - ref.precision * ref.precision) / (n - 1.0)));
  const Eigen::RowVectorXd mean = r.scaled.colwise().mean();
  ref.variety = ((r.scaled.rowwise() - mean).array().square().colwise().sum() / (n - 1.0)).mean();
  return ref;
}

void CheckAgainstNaive(const std::vector<int>& ms) {
  const RegionSurvey& s = Survey300();
  const int level = 1;
  const std::size_t samples = 2000;
  PvlRegionEstimator chain(s.gp, s.boundaries, level, samples, 7);
  for (const int m : ms) {
    const auto classifier = Classifier(s, level, m);
    const RegionEstimate e = *chain.Next(classifier);
    const Reference ref = Naive(s, *classifier, level, 20000);
    INFO("m = " << m << ": estimate " << e.precision << " ± " << e.precision_se << ", naive "
                << ref.precision << " ± " << ref.se);
    REQUIRE(e.samples == samples);
    CHECK(std::abs(e.precision - ref.precision) <=
          4.0 * std::sqrt(e.precision_se * e.precision_se + ref.se * ref.se));
    // The variety's relative sd at 2,000 points is a few per cent.
    CHECK(std::abs(e.variety - ref.variety) <= 0.12 * ref.variety);
  }
}

}  // namespace

TEST_CASE("region_chain: estimates along growing m match naive rejection of each region",
          "[region]") {
  CheckAgainstNaive({24, 30, 40, 55, 75});
}

TEST_CASE("region_chain: a sequence whose regions shrink still matches naive rejection",
          "[region]") {
  CheckAgainstNaive({75, 40, 24});
}

TEST_CASE("region_chain: the first estimate is the mean confidence of SampleExact's points",
          "[region]") {
  const RegionSurvey& s = Survey300();
  const auto classifier = Classifier(s, 2, 20);
  PvlRegionEstimator chain(s.gp, s.boundaries, 2, 500, 11);
  const RegionEstimate e = *chain.Next(classifier);
  const PvlCover cover = *PvlCover::Build(*classifier);
  SampleOptions so;
  so.count = 500;
  so.seed = 11;
  so.stream = 1;
  so.max_attempts = kEstimateMaxProposalsPerSample * 500;
  const SampleResult r = *SampleExact(cover, so);
  REQUIRE(r.scaled.rows() == 500);
  double sum = 0.0;
  for (Eigen::Index i = 0; i < r.scaled.rows(); ++i) {
    const Eigen::VectorXd x = r.scaled.row(i).transpose();
    sum += LevelConfidence(s.gp->Predict(x.data()), s.boundaries, 2);
  }
  CHECK(e.samples == 500);
  CHECK(std::abs(e.precision - sum / 500.0) < 1e-12);
  CHECK(chain.evaluated() + chain.skipped() == 500);
}

TEST_CASE("region_chain: nested regions reuse points, deterministically", "[region]") {
  const RegionSurvey& s = Survey300();
  std::vector<std::shared_ptr<const PvlClassifier>> classifiers;
  for (int m = 30; m <= 75; m += 5) classifiers.push_back(Classifier(s, 1, m));
  PvlRegionEstimator a(s.gp, s.boundaries, 1, 500, 3);
  PvlRegionEstimator b(s.gp, s.boundaries, 1, 500, 3);
  for (const auto& c : classifiers) {
    const RegionEstimate x = *a.Next(c);
    const RegionEstimate y = *b.Next(c);
    CHECK(x.precision == y.precision);
    CHECK(x.variety == y.variety);
    CHECK(x.samples == 500);
  }
  // 10 estimates of 500 points; without reuse every one would be evaluated.
  INFO("evaluated " << a.evaluated() << ", skipped " << a.skipped());
  CHECK(a.evaluated() + a.skipped() >= 500);
  CHECK(a.evaluated() + a.skipped() < 10 * 500 / 2);
  CHECK(a.evaluated() == b.evaluated());
  CHECK(a.skipped() == b.skipped());
}

TEST_CASE("region_chain: an empty region gives no samples and the chain goes on", "[region]") {
  const RegionSurvey& s = Survey300();
  PvlOptions none;
  none.r = 1e-6;  // no point has n = 6 witnesses that close
  const auto empty = std::make_shared<const PvlClassifier>(*PvlClassifier::Train(*s.data, 1, none));
  PvlRegionEstimator chain(s.gp, s.boundaries, 1, 200, 5);
  const RegionEstimate e = *chain.Next(empty);
  CHECK(e.samples == 0);
  CHECK(std::isnan(e.precision));
  CHECK(chain.Next(Classifier(s, 1, 40))->samples == 200);
  CHECK(chain.Next(empty)->samples == 0);
  // Bad arguments name the field.
  PvlRegionEstimator few(s.gp, s.boundaries, 1, 1, 5);
  CHECK(few.Next(Classifier(s, 1, 40)).error().field() == "samples");
  PvlRegionEstimator level(s.gp, s.boundaries, 9, 100, 5);
  CHECK(level.Next(Classifier(s, 1, 40)).error().field() == "level");
  PvlRegionEstimator blind(nullptr, s.boundaries, 1, 100, 5);
  CHECK(blind.Next(Classifier(s, 1, 40)).error().field() == "perception");
}
