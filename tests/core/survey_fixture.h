// tests/core/survey_fixture.h — seeded synthetic surveys of any size for the trade-off
// tests and benchmarks (tests/bench/tradeoff_bench.cpp), beside the 64-face sweep of
// sweep_fixture.h:
//   * RandomSurvey(faces, seed): faces uniform in the default stimulus box (angle −8..16,
//     extension 0.34..0.52, dental show 0..0.24), rated by sweep_fixture.h's synthetic mean
//     rating plus N(0, 0.3²) noise, cut into 4 bins by quartiles (ties by index), ids
//     s000000.., minmax scaled;
//   * CornerSurvey(): issue 19's degenerate "corner set": the 8 corners of the box, 4 faces
//     at each corner, one per level (32 faces; every vote fraction is 0.25).
// Header-only, like sweep_fixture.h. Never fails.
#ifndef SMILED_TESTS_CORE_SURVEY_FIXTURE_H_
#define SMILED_TESTS_CORE_SURVEY_FIXTURE_H_

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <numeric>
#include <vector>

#include "smiled/pvl.h"
#include "smiled/random.h"

namespace smiled::test {

inline PvlDataset RandomSurvey(int faces, std::uint64_t seed) {
  Rng rng = MakeRng(seed);
  PvlDataset ds;
  ds.features.resize(faces, 3);
  std::vector<double> rating(static_cast<std::size_t>(faces));
  for (int i = 0; i < faces; ++i) {
    const double a = -8.0 + 24.0 * Uniform01(rng);
    const double e = 0.34 + 0.18 * Uniform01(rng);
    const double d = 0.24 * Uniform01(rng);
    // Box–Muller from two uniforms: N(0, 1).
    const double u1 = 1.0 - Uniform01(rng), u2 = Uniform01(rng);
    const double z = std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
    ds.features.row(i) << a, e, d;
    rating[static_cast<std::size_t>(i)] =
        2.0 + 0.11 * a + 7.3 * (e - 0.34) - 31.0 * (d - 0.13) * (d - 0.13) + 0.3 * z;
    char id[16];
    std::snprintf(id, sizeof id, "s%06d", i);
    ds.ids.push_back(id);
  }
  std::vector<int> order(static_cast<std::size_t>(faces));
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    const double ra = rating[static_cast<std::size_t>(a)], rb = rating[static_cast<std::size_t>(b)];
    return ra != rb ? ra < rb : a < b;
  });
  ds.labels.assign(static_cast<std::size_t>(faces), 0);
  for (int k = 0; k < faces; ++k) {
    ds.labels[static_cast<std::size_t>(order[static_cast<std::size_t>(k)])] =
        static_cast<int>(static_cast<long long>(k) * 4 / faces);
  }
  ds.num_levels = 4;
  ds.scaling = *Scaling::Fit(ScalingMethod::kMinMax, ds.features);
  return ds;
}

inline PvlDataset CornerSurvey() {
  PvlDataset ds;
  ds.features.resize(32, 3);
  int i = 0;
  for (int c = 0; c < 8; ++c) {
    for (int level = 0; level < 4; ++level) {
      ds.features.row(i) << ((c & 1) ? 16.0 : -8.0), ((c & 2) ? 0.52 : 0.34),
          ((c & 4) ? 0.24 : 0.0);
      char id[16];
      std::snprintf(id, sizeof id, "c%d-%d", c, level);
      ds.ids.push_back(id);
      ds.labels.push_back(level);
      ++i;
    }
  }
  ds.num_levels = 4;
  ds.scaling = *Scaling::Fit(ScalingMethod::kMinMax, ds.features);
  return ds;
}

}  // namespace smiled::test

#endif  // SMILED_TESTS_CORE_SURVEY_FIXTURE_H_
