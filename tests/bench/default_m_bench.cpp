// The default m at 32..5,000 faces (issue 19 §2; the rule is DefaultM in smiled/pvl.h):
// for simulated surveys (server/simulate/random_survey.h: uniform stimuli in the sweep's
// box, 8 simulated ratings each), the pipeline of the trainer up to PVL (suppression, the
// optimal partition, r = auto, n = 6, t = 0.3), then per level and m setting: whether the
// positive region is empty (the cover proves it), and, from 1,000 points drawn with
// SampleExact, the true precision (share of points whose ExpectedRating lies in the level's
// interval, fidelity.h's measure) and the variety (DESIGN §4: mean per-feature variance,
// scaled space). Settings: m = 8 (the fixed default before), the rule
// max(8, ceil(f·positives)) for f = 1/8, 1/4, 1/2, and every positive kept.
// Not a timing benchmark: it prints a table (its figures are in smiled/pvl.h above DefaultM).
// Run: default_m_bench [seeds] [sizes...]   (default 3 seeds, 32 64 125 250 500 1000 2000
// 5000; about a minute in Release).
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <string>
#include <vector>

#include "server/simulate/random_survey.h"
#include "smiled/binning.h"
#include "smiled/perception.h"
#include "smiled/pvl.h"
#include "smiled/sampler.h"
#include "smiled/scaling.h"
#include "smiled/stats.h"

using namespace smiled;
using namespace smiled::server;

namespace {

struct Setting {
  const char* name;
  double fraction;  // 0: fixed 8; > 1: every positive
};

struct Cell {
  int levels = 0, empty = 0, sampled = 0;
  double precision = 0, variety = 0, m = 0;
};

double Variety(const Eigen::MatrixXd& x) {
  const Eigen::RowVectorXd mean = x.colwise().mean();
  const double n = static_cast<double>(x.rows());
  return ((x.rowwise() - mean).colwise().squaredNorm() / (n - 1.0)).mean();
}

}  // namespace

int main(int argc, char** argv) {
  const int seeds = argc > 1 ? std::atoi(argv[1]) : 3;
  std::vector<int> sizes;
  for (int i = 2; i < argc; ++i) sizes.push_back(std::atoi(argv[i]));
  if (sizes.empty()) sizes = {32, 64, 125, 250, 500, 1000, 2000, 5000};
  const std::vector<Setting> settings = {
      {"m=8", 0.0}, {"f=1/8", 0.125}, {"f=1/4", 0.25}, {"f=1/2", 0.5}, {"all", 2.0}};
  std::printf("%6s %-6s %7s %6s %9s %9s %9s\n", "faces", "m", "levels", "empty", "mean_m",
              "precision", "variety");
  for (int faces : sizes) {
    std::vector<Cell> cells(settings.size());
    for (int seed = 1; seed <= seeds; ++seed) {
      simulate::RandomSurveyOptions so;
      so.faces = faces;
      so.seed = static_cast<std::uint64_t>(seed);
      auto survey = simulate::SimulateRandomSurvey(so);
      auto snapshot = simulate::SnapshotOf(*survey);
      std::vector<FaceAggregate> aggregates;
      for (const auto& f : snapshot->faces)
        aggregates.push_back({f.face.id, *f.aggregate.ToAggregate()});
      auto verdicts = Suppress(aggregates, {});
      std::vector<FaceMean> means;
      std::vector<int> row;
      for (std::size_t i = 0; i < verdicts->faces.size(); ++i) {
        const FaceVerdict& v = verdicts->faces[i];
        if (v.status != FaceStatus::kUsed) continue;
        means.push_back(
            {v.id, v.mean, v.n, v.sd.value_or(std::numeric_limits<double>::quiet_NaN())});
        row.push_back(static_cast<int>(i));
      }
      auto rebin = Rebin(means, {});
      if (!rebin || rebin->k == 0) {
        std::printf("%6d seed %d: no k (%s)\n", faces, seed,
                    rebin ? rebin->reason.c_str() : "error");
        continue;
      }
      std::map<std::string, int> bin_of;
      std::vector<double> lo, hi;
      for (const Bin& b : rebin->bins) {
        for (const auto& id : b.face_ids) bin_of[id] = static_cast<int>(b.index);
        lo.push_back(b.lower);
        hi.push_back(b.upper);
      }
      const std::vector<double> bounds = *LevelBoundaries(lo, hi);
      PvlDataset ds;
      Eigen::MatrixXd all(static_cast<Eigen::Index>(snapshot->faces.size()), 3);
      for (std::size_t i = 0; i < snapshot->faces.size(); ++i)
        all.row(static_cast<Eigen::Index>(i)) = snapshot->faces[i].face.features.transpose();
      ds.scaling = *Scaling::Fit(ScalingMethod::kMinMax, all);
      ds.features.resize(static_cast<Eigen::Index>(bin_of.size()), 3);
      Eigen::Index r = 0;
      for (const auto& f : snapshot->faces) {
        auto it = bin_of.find(f.face.id);
        if (it == bin_of.end()) continue;
        ds.ids.push_back(f.face.id);
        ds.labels.push_back(it->second);
        ds.features.row(r++) = f.face.features.transpose();
      }
      ds.num_levels = static_cast<int>(rebin->bins.size());
      auto data = PvlData::Create(ds);
      for (int level = 0; level < ds.num_levels; ++level) {
        int positives = 0;
        for (int l : ds.labels) positives += l == level ? 1 : 0;
        const double lower = level == 0 ? -1e9 : bounds[static_cast<std::size_t>(level - 1)];
        const double upper =
            level + 1 == ds.num_levels ? 1e9 : bounds[static_cast<std::size_t>(level)];
        for (std::size_t s = 0; s < settings.size(); ++s) {
          PvlOptions o;
          const double f = settings[s].fraction;
          o.m = f == 0.0 ? 8 : std::max(8, static_cast<int>(std::ceil(f * positives)));
          if (f > 1.0) o.m = std::max(1, positives);
          auto c = PvlClassifier::Train(*data, level, o);
          auto cover = PvlCover::Build(*c);
          Cell& cell = cells[s];
          ++cell.levels;
          cell.m += std::min(*o.m, positives);
          if (cover->stats().empty) {
            ++cell.empty;
            continue;
          }
          SampleOptions so2;
          so2.count = 1000;
          so2.seed = 1;
          auto sampled = SampleExact(*cover, so2);
          if (!sampled || sampled->points.rows() < 2) {
            ++cell.empty;
            continue;
          }
          int inside = 0;
          for (Eigen::Index i = 0; i < sampled->points.rows(); ++i) {
            const FeatureVector x(sampled->points(i, 0), sampled->points(i, 1),
                                  sampled->points(i, 2));
            const double rating = simulate::ExpectedRating(x);
            inside += rating >= lower && rating < upper ? 1 : 0;
          }
          ++cell.sampled;
          cell.precision +=
              static_cast<double>(inside) / static_cast<double>(sampled->points.rows());
          cell.variety += Variety(sampled->scaled);
        }
      }
    }
    for (std::size_t s = 0; s < settings.size(); ++s) {
      const Cell& c = cells[s];
      std::printf("%6d %-6s %7d %6d %9.1f %9.3f %9.4f\n", faces, settings[s].name, c.levels,
                  c.empty, c.m / std::max(1, c.levels), c.sampled ? c.precision / c.sampled : NAN,
                  c.sampled ? c.variety / c.sampled : NAN);
    }
    std::fflush(stdout);
  }
  return 0;
}
