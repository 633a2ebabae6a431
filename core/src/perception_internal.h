// Internals of the perception model (smiled/perception.h) shared by perception.cpp (the
// posterior) and perception_fit.cpp (the likelihood, its gradient and the fit).
#ifndef SMILED_PERCEPTION_INTERNAL_H_
#define SMILED_PERCEPTION_INTERNAL_H_

#include <cmath>

#include <Eigen/Core>

#include "smiled/perception.h"
#include "smiled/status.h"

namespace smiled::perception_internal {

inline constexpr double kSqrt5 = 2.23606797749978969640917366873128;
inline constexpr double kLog2Pi = 1.83787706640934548356065947281124;

// Matérn 5/2 of the ARD distance r (§11, eq. kernel): σ_f² (1 + √5 r + 5r²/3) e^{−√5 r},
// written as scikit-learn writes it (s = √5 r; 1 + s + s²/3).
inline double Matern52(double signal_variance, double r) {
  const double s = kSqrt5 * r;
  return signal_variance * (1.0 + s + s * s / 3.0) * std::exp(-s);
}

// The GP conditioned at fixed θ: what Condition keeps and what the likelihood needs.
struct Factorization {
  Eigen::MatrixXd z;      // d × n: face i's features divided by ℓ, one column per face
  Eigen::MatrixXd l;      // n × n lower Cholesky factor of K_y (strict upper part zero)
  Eigen::VectorXd alpha;  // K_y⁻¹ (y − μ0)
  double log_marginal_likelihood = 0.0;  // R&W eq. 2.30
};

// Builds K_y = K + diag(s² + σ_n²) and factors it, then sets the mean (SetMean).
// `data` and `theta` must be valid (Validate() ok, theta of data's dimension).
// FailedPrecondition when K_y is not positive definite in floating point.
Result<Factorization> Factorize(const PerceptionData& data, const GpHyperparameters& theta);

// The first half of Factorize: z and l (which do not depend on μ0); alpha and the
// likelihood are left unset. Same preconditions and errors.
Status FactorCovariance(const PerceptionData& data, const GpHyperparameters& theta,
                        Factorization* f);

// The second half: alpha and the log marginal likelihood for prior mean `mean`.
void SetMean(const PerceptionData& data, double mean, Factorization* f);

// The μ0 that maximises the likelihood for the other hyperparameters of a factorisation
// (generalised least squares: 1ᵀK_y⁻¹y / 1ᵀK_y⁻¹1), clamped into [lo, hi].
double BestMean(const PerceptionData& data, const Factorization& f, double lo, double hi);

// L⁻¹ (lower triangular, n × n) from the Cholesky factor.
Eigen::MatrixXd InverseOfLower(const Eigen::MatrixXd& l);

}  // namespace smiled::perception_internal

#endif  // SMILED_PERCEPTION_INTERNAL_H_
