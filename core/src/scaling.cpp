// Scaling of facial space (DESIGN §2): minmax / zscore / none.
#include "smiled/scaling.h"

#include <cmath>
#include <string>

namespace smiled {

std::string_view ScalingMethodName(ScalingMethod method) {
  switch (method) {
    case ScalingMethod::kMinMax:
      return "minmax";
    case ScalingMethod::kZScore:
      return "zscore";
    case ScalingMethod::kNone:
      return "none";
  }
  return "minmax";
}

Result<ScalingMethod> ParseScalingMethod(std::string_view name) {
  if (name == "minmax") return ScalingMethod::kMinMax;
  if (name == "zscore") return ScalingMethod::kZScore;
  if (name == "none") return ScalingMethod::kNone;
  return Unexpected(Status::InvalidArgument(
      "unknown scaling method '" + std::string(name) + "' (expected minmax, zscore or none)",
      "scaling.method"));
}

Result<Scaling> Scaling::Fit(ScalingMethod method, const Eigen::MatrixXd& points) {
  if (points.rows() == 0 || points.cols() == 0) {
    return Unexpected(
        Status::InvalidArgument("scaling needs at least one stimulus and one feature", "points"));
  }
  if (!points.allFinite()) {
    return Unexpected(Status::InvalidArgument("stimulus features must be finite", "points"));
  }
  Eigen::VectorXd lower = points.colwise().minCoeff().transpose();
  Eigen::VectorXd upper = points.colwise().maxCoeff().transpose();
  Eigen::VectorXd mean, sd;
  if (method == ScalingMethod::kZScore) {
    const auto n = static_cast<double>(points.rows());
    mean = points.colwise().sum().transpose() / n;
    sd.resize(points.cols());
    for (Eigen::Index j = 0; j < points.cols(); ++j) {
      double ss = 0.0;
      for (Eigen::Index i = 0; i < points.rows(); ++i) {
        const double d = points(i, j) - mean(j);
        ss += d * d;
      }
      sd(j) = std::sqrt(ss / n);
    }
  }
  return FromParameters(method, std::move(lower), std::move(upper), std::move(mean), std::move(sd));
}

Result<Scaling> Scaling::FromParameters(ScalingMethod method, Eigen::VectorXd lower,
                                        Eigen::VectorXd upper, Eigen::VectorXd mean,
                                        Eigen::VectorXd sd) {
  Scaling s;
  s.method = method;
  s.lower = std::move(lower);
  s.upper = std::move(upper);
  if (method == ScalingMethod::kZScore) {
    s.mean = std::move(mean);
    s.sd = std::move(sd);
  }
  if (Status st = s.Validate(); !st.ok()) return Unexpected(st);
  return s;
}

Status Scaling::Validate() const {
  if (lower.size() == 0) return Status::InvalidArgument("scaling has no features", "scaling");
  if (upper.size() != lower.size()) {
    return Status::InvalidArgument("lower and upper differ in size", "scaling.upper");
  }
  if (!lower.allFinite() || !upper.allFinite()) {
    return Status::InvalidArgument("scaling bounds must be finite", "scaling.lower");
  }
  for (Eigen::Index j = 0; j < lower.size(); ++j) {
    if (lower(j) > upper(j)) {
      return Status::InvalidArgument("lower exceeds upper for feature " + std::to_string(j),
                                     "scaling.lower");
    }
    // A width beyond DBL_MAX would scale every point to NaN (inf / inf).
    if (!std::isfinite(upper(j) - lower(j))) {
      return Status::InvalidArgument("the range of feature " + std::to_string(j) +
                                         " is too wide to scale (upper - lower overflows)",
                                     "scaling.upper");
    }
  }
  if (method == ScalingMethod::kZScore) {
    if (mean.size() != lower.size() || sd.size() != lower.size()) {
      return Status::InvalidArgument("zscore needs mean and sd per feature", "scaling.mean");
    }
    if (!mean.allFinite() || !sd.allFinite() || (sd.array() < 0.0).any()) {
      return Status::InvalidArgument("zscore mean/sd must be finite, sd >= 0", "scaling.sd");
    }
  }
  return Status::Ok();
}

double Scaling::offset(int feature) const {
  switch (method) {
    case ScalingMethod::kMinMax:
      return lower(feature);
    case ScalingMethod::kZScore:
      return mean(feature);
    case ScalingMethod::kNone:
      return 0.0;
  }
  return 0.0;
}

double Scaling::divisor(int feature) const {
  double d = 1.0;
  switch (method) {
    case ScalingMethod::kMinMax:
      d = upper(feature) - lower(feature);
      break;
    case ScalingMethod::kZScore:
      d = sd(feature);
      break;
    case ScalingMethod::kNone:
      d = 1.0;
      break;
  }
  return d > 0.0 ? d : 1.0;
}

Eigen::VectorXd Scaling::Forward(const Eigen::VectorXd& raw) const {
  Eigen::VectorXd out(raw.size());
  for (Eigen::Index j = 0; j < raw.size(); ++j) {
    const int f = static_cast<int>(j);
    out(j) = (raw(j) - offset(f)) / divisor(f);
  }
  return out;
}

Eigen::VectorXd Scaling::Inverse(const Eigen::VectorXd& scaled) const {
  Eigen::VectorXd out(scaled.size());
  for (Eigen::Index j = 0; j < scaled.size(); ++j) {
    const int f = static_cast<int>(j);
    out(j) = scaled(j) * divisor(f) + offset(f);
  }
  return out;
}

Eigen::MatrixXd Scaling::ForwardRows(const Eigen::MatrixXd& raw) const {
  Eigen::MatrixXd out(raw.rows(), raw.cols());
  for (Eigen::Index j = 0; j < raw.cols(); ++j) {
    const int f = static_cast<int>(j);
    const double o = offset(f), d = divisor(f);
    for (Eigen::Index i = 0; i < raw.rows(); ++i) out(i, j) = (raw(i, j) - o) / d;
  }
  return out;
}

Eigen::MatrixXd Scaling::InverseRows(const Eigen::MatrixXd& scaled) const {
  Eigen::MatrixXd out(scaled.rows(), scaled.cols());
  for (Eigen::Index j = 0; j < scaled.cols(); ++j) {
    const int f = static_cast<int>(j);
    const double o = offset(f), d = divisor(f);
    for (Eigen::Index i = 0; i < scaled.rows(); ++i) out(i, j) = scaled(i, j) * d + o;
  }
  return out;
}

}  // namespace smiled
