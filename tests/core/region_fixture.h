// tests/core/region_fixture.h — synthetic surveys for the region tests and benchmarks: PVL
// data plus a perception model conditioned at fixed hyperparameters (no Fit), so the
// sampler's tests do not depend on the optimiser.
//
//   faces = 64:  the default 4×4×4 sweep (sweep_fixture.h) with the sweep's synthetic
//                rating plus a small deterministic wobble (so no two faces tie);
//   otherwise:   `faces` stimuli uniform in the sweep's box, rating = the same function plus
//                Gaussian noise of sd `se` (seeded).
// Bins: quartiles of the face means (4 levels, no overlap), boundaries from
// LevelBoundaries. Header-only, like sweep_fixture.h.
#ifndef SMILED_TESTS_CORE_REGION_FIXTURE_H_
#define SMILED_TESTS_CORE_REGION_FIXTURE_H_

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <numeric>
#include <vector>

#include "smiled/perception.h"
#include "smiled/pvl.h"
#include "smiled/random.h"
#include "smiled/region.h"
#include "sweep_fixture.h"

namespace smiled::test {

struct RegionSurvey {
  std::shared_ptr<const PvlData> data;
  std::shared_ptr<const PerceptionModel> gp;
  std::vector<double> boundaries;
  Eigen::VectorXd y;
};

inline double SurveyRating(double angle, double ext, double dental) {
  return 2.0 + 0.11 * angle + 7.3 * (ext - 0.34) - 31.0 * (dental - 0.13) * (dental - 0.13);
}

struct SurveyOptions {
  int faces = 64;
  double se = 0.15;  // every face's standard error (also the noise sd when faces != 64)
  double length_scale = 0.5;
  double signal_sd = 1.0;
  double noise_sd = 0.05;
  std::uint64_t seed = 1;
};

inline RegionSurvey MakeSurvey(const SurveyOptions& o = {}) {
  PvlDataset ds = Sweep();
  Eigen::VectorXd y(o.faces);
  if (o.faces == 64) {
    for (int i = 0; i < 64; ++i) {
      y(i) = SurveyRating(ds.features(i, 0), ds.features(i, 1), ds.features(i, 2)) +
             0.05 * std::sin(7.0 * i + 1.0);
    }
  } else {
    Rng rng = MakeRng(o.seed, 17);
    ds.features.resize(o.faces, 3);
    ds.ids.clear();
    for (int i = 0; i < o.faces; ++i) {
      ds.features.row(i) << UniformReal(rng, -8, 16), UniformReal(rng, 0.34, 0.52),
          UniformReal(rng, 0.0, 0.24);
      char id[16];
      std::snprintf(id, sizeof id, "g%05d", i);
      ds.ids.push_back(id);
      // Box–Muller: one standard normal from two uniforms.
      const double u1 = 1.0 - Uniform01(rng), u2 = Uniform01(rng);
      const double z = std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
      y(i) = SurveyRating(ds.features(i, 0), ds.features(i, 1), ds.features(i, 2)) + o.se * z;
    }
    ds.scaling = *Scaling::Fit(ScalingMethod::kMinMax, ds.features);
  }
  std::vector<int> order(static_cast<std::size_t>(o.faces));
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int a, int b) { return y(a) < y(b); });
  ds.labels.assign(static_cast<std::size_t>(o.faces), 0);
  std::vector<double> bmin(4, 1e300), bmax(4, -1e300);
  for (int k = 0; k < o.faces; ++k) {
    const int face = order[static_cast<std::size_t>(k)];
    const int bin = k * 4 / o.faces;
    ds.labels[static_cast<std::size_t>(face)] = bin;
    bmin[static_cast<std::size_t>(bin)] = std::min(bmin[static_cast<std::size_t>(bin)], y(face));
    bmax[static_cast<std::size_t>(bin)] = std::max(bmax[static_cast<std::size_t>(bin)], y(face));
  }
  ds.num_levels = 4;
  RegionSurvey s;
  s.data = std::make_shared<const PvlData>(*PvlData::Create(ds));
  s.boundaries = *LevelBoundaries(bmin, bmax);
  s.y = y;
  PerceptionData pd;
  pd.x.resize(o.faces, 3);
  for (int i = 0; i < o.faces; ++i) {
    for (int k = 0; k < 3; ++k) pd.x(i, k) = s.data->scaled_point(i)[k];
  }
  pd.y = y;
  pd.se = Eigen::VectorXd::Constant(o.faces, o.se);
  GpHyperparameters th;
  th.length_scales = Eigen::VectorXd::Constant(3, o.length_scale);
  th.signal_sd = o.signal_sd;
  th.noise_sd = o.noise_sd;
  th.mean = y.mean();
  s.gp = std::make_shared<const PerceptionModel>(*PerceptionModel::Condition(pd, th));
  return s;
}

// 300 noisy faces with a short length scale (about 75 positives per level): most boundary
// proposals need σ(x), as at 2,000 faces, at a cost a test can pay; built once per program.
inline const RegionSurvey& NoisySurvey300() {
  static const RegionSurvey s = [] {
    SurveyOptions o;
    o.faces = 300;
    o.se = 0.2;
    o.length_scale = 0.3;
    return MakeSurvey(o);
  }();
  return s;
}

// The region of `level` on a survey: its PVL classifier at the default options, its model,
// bins and the sampling domain of its data.
inline RegionSpec LevelSpec(const RegionSurvey& s, RegionKind kind, int level, double c) {
  RegionSpec spec;
  spec.kind = kind;
  spec.classifier =
      std::make_shared<const PvlClassifier>(*PvlClassifier::Train(*s.data, level, {}));
  spec.perception = s.gp;
  spec.boundaries = s.boundaries;
  spec.level = level;
  spec.min_confidence = c;
  return spec;
}

}  // namespace smiled::test

#endif  // SMILED_TESTS_CORE_REGION_FIXTURE_H_
