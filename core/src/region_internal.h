// Internals shared by the region's files (region_sample.cpp, region_grid.cpp): the rounding
// margin of a computed posterior variance, as derived for PosteriorBoxBounds
// (region_bounds.cpp).
#ifndef SMILED_REGION_INTERNAL_H_
#define SMILED_REGION_INTERNAL_H_

#include <algorithm>
#include <cmath>
#include <limits>

#include "smiled/perception.h"

namespace smiled::region_internal {

// The range [min D, max D] of the diagonal noise terms D_i = s_i² + σ_n² of a model's K_y.
struct NoiseRange {
  double min = 0.0;
  double max = 0.0;
};
inline NoiseRange DiagonalNoise(const PerceptionModel& model) {
  const double sn2 = model.hyperparameters().noise_sd * model.hyperparameters().noise_sd;
  const Eigen::VectorXd& se = model.data().se;
  return {se.array().square().minCoeff() + sn2, se.array().square().maxCoeff() + sn2};
}

// m = max(1e-12, 8 n ε cond(L)) σ_f², cond(L) ≤ √((n σ_f² + max D) / min D): the margin of a
// computed σ² for a system of `n` faces with noise terms in `d`.
inline double VarMargin(double n, double signal_var, NoiseRange d) {
  const double cond_l = std::sqrt((n * signal_var + d.max) / d.min);
  return std::max(1e-12, 8.0 * n * std::numeric_limits<double>::epsilon() * cond_l) * signal_var;
}

}  // namespace smiled::region_internal

#endif  // SMILED_REGION_INTERNAL_H_
