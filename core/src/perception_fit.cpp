// The perception model's hyperparameters (DESIGN §11): the log marginal likelihood, its
// analytic gradient, and the L-BFGS-B fit from fixed starts.
#include <cmath>

#include "perception_internal.h"
#include "smiled/perception.h"

namespace smiled {

Result<double> LogMarginalLikelihood(const PerceptionData& data, const GpHyperparameters& theta,
                                     Eigen::VectorXd* gradient) {
  if (Status s = data.Validate(); !s.ok()) return Unexpected(s);
  if (Status s = theta.Validate(static_cast<int>(data.x.cols())); !s.ok()) return Unexpected(s);
  Result<perception_internal::Factorization> f = perception_internal::Factorize(data, theta);
  if (!f) return Unexpected(f.error());
  if (gradient != nullptr) return Unexpected(Status::Internal("gradient: not yet"));
  return f->log_marginal_likelihood;
}

Result<PerceptionModel> PerceptionModel::Fit(PerceptionData, const PerceptionFitOptions&,
                                             PerceptionFitSummary*) {
  return Unexpected(Status::Unimplemented("PerceptionModel::Fit: not yet"));
}

}  // namespace smiled
