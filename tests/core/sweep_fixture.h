// tests/core/sweep_fixture.h — the 64-face data set the PVL, sampler and trade-off tests
// and the PVL benchmarks share: the default 4×4×4 stimulus sweep (DESIGN §2), ids
// f000..f063, minmax scaled, with 4 bins of 16 faces cut by quartiles of a synthetic,
// deterministic mean rating
//     rating = 2 + 0.11·angle + 7.3·(extension − 0.34) − 31·(dental − 0.13)²
// (increasing with angle and extension, peaked in dental show; ties broken by index).
//
// Included by tests/core/*_test.cpp (same folder) and tests/bench/pvl_bench.cpp (as
// "core/sweep_fixture.h", tests/ being on the bench include path). Header-only: both the
// Catch2 and the benchmark executables compile it without a shared test library.
#ifndef SMILED_TESTS_CORE_SWEEP_FIXTURE_H_
#define SMILED_TESTS_CORE_SWEEP_FIXTURE_H_

#include <algorithm>
#include <cstddef>
#include <cstdio>
#include <numeric>
#include <vector>

#include "smiled/pvl.h"

namespace smiled::test {

// A fresh copy of the sweep on every call (tests modify it). Never fails.
inline PvlDataset Sweep() {
  const double angle[] = {-8, 0, 8, 16}, ext[] = {0.34, 0.40, 0.46, 0.52},
               dental[] = {0.0, 0.08, 0.16, 0.24};
  PvlDataset ds;
  ds.features.resize(64, 3);
  std::vector<double> rating;
  int i = 0;
  for (double a : angle)
    for (double e : ext)
      for (double d : dental) {
        char id[16];
        std::snprintf(id, sizeof id, "f%03d", i);
        ds.ids.push_back(id);
        ds.features.row(i) << a, e, d;
        rating.push_back(2.0 + 0.11 * a + 7.3 * (e - 0.34) - 31.0 * (d - 0.13) * (d - 0.13));
        ++i;
      }
  std::vector<int> order(64);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    return rating[static_cast<size_t>(a)] != rating[static_cast<size_t>(b)]
               ? rating[static_cast<size_t>(a)] < rating[static_cast<size_t>(b)]
               : a < b;
  });
  ds.labels.assign(64, 0);
  for (int k = 0; k < 64; ++k)
    ds.labels[static_cast<size_t>(order[static_cast<size_t>(k)])] = k / 16;
  ds.num_levels = 4;
  ds.scaling = *Scaling::Fit(ScalingMethod::kMinMax, ds.features);
  return ds;
}

// The sweep as PvlData, built once per process on first use (thread-safe: a function-local
// static) and shared read-only.
inline const PvlData& SweepData() {
  static const PvlData data = *PvlData::Create(Sweep());
  return data;
}

}  // namespace smiled::test

#endif  // SMILED_TESTS_CORE_SWEEP_FIXTURE_H_
