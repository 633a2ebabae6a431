// The perception model's posterior at fixed hyperparameters (DESIGN §11): validation, the
// Cholesky factorisation of K_y, the posterior mean and sd, leave-one-out diagnostics and
// the level confidence. The likelihood's gradient and the fit are in perception_fit.cpp.
//
// Eigen's malloc guard is compiled into this file, so a test can check that Predict does
// not allocate once its per-thread buffer has grown (see solver.cpp for the same pattern).
#ifndef EIGEN_RUNTIME_NO_MALLOC
#define EIGEN_RUNTIME_NO_MALLOC
#endif

#include "smiled/perception.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

#include <Eigen/Cholesky>

#include "perception_internal.h"

namespace smiled {

using perception_internal::Factorization;
using perception_internal::kLog2Pi;
using perception_internal::Matern52;

namespace {

bool PositiveFinite(double v) { return std::isfinite(v) && v > 0.0; }

// Φ(b) − Φ(a) for a ≤ b, computed on the side of the mean where it does not cancel.
double NormalMass(double a, double b) {
  constexpr double kInvSqrt2 = 0.70710678118654752440084436210485;
  if (a >= 0.0) return 0.5 * (std::erfc(a * kInvSqrt2) - std::erfc(b * kInvSqrt2));
  if (b <= 0.0) return 0.5 * (std::erfc(-b * kInvSqrt2) - std::erfc(-a * kInvSqrt2));
  return 1.0 - 0.5 * std::erfc(-a * kInvSqrt2) - 0.5 * std::erfc(b * kInvSqrt2);
}

}  // namespace

Status PerceptionData::Validate() const {
  const Eigen::Index n = x.rows();
  if (n < 1) return Status::InvalidArgument("the perception model needs at least one face", "x");
  if (x.cols() < 1 || x.cols() > 8) {
    return Status::InvalidArgument(
        "x must have between 1 and 8 feature columns, got " + std::to_string(x.cols()), "x");
  }
  if (!x.allFinite()) return Status::InvalidArgument("face features must be finite", "x");
  if (y.size() != n) {
    return Status::InvalidArgument("y must have one value per row of x (" + std::to_string(n) +
                                       "), got " + std::to_string(y.size()),
                                   "y");
  }
  if (!y.allFinite()) return Status::InvalidArgument("face means must be finite", "y");
  if (se.size() != n) {
    return Status::InvalidArgument("se must have one value per row of x (" + std::to_string(n) +
                                       "), got " + std::to_string(se.size()),
                                   "se");
  }
  if (!se.allFinite() || (se.array() < 0.0).any()) {
    return Status::InvalidArgument("standard errors must be finite and >= 0", "se");
  }
  return Status::Ok();
}

Status GpHyperparameters::Validate(int dim) const {
  if (length_scales.size() != dim) {
    return Status::InvalidArgument("length_scales must have " + std::to_string(dim) +
                                       " values (one per feature), got " +
                                       std::to_string(length_scales.size()),
                                   "length_scales");
  }
  for (Eigen::Index j = 0; j < length_scales.size(); ++j) {
    if (!PositiveFinite(length_scales(j))) {
      return Status::InvalidArgument("length scales must be finite and > 0",
                                     "length_scales[" + std::to_string(j) + "]");
    }
  }
  if (!PositiveFinite(signal_sd)) {
    return Status::InvalidArgument("signal_sd must be finite and > 0", "signal_sd");
  }
  if (!PositiveFinite(noise_sd)) {
    return Status::InvalidArgument("noise_sd must be finite and > 0", "noise_sd");
  }
  if (!std::isfinite(mean)) return Status::InvalidArgument("mean must be finite", "mean");
  return Status::Ok();
}

namespace perception_internal {

Status FactorCovariance(const PerceptionData& data, const GpHyperparameters& theta,
                        Factorization* f) {
  const Eigen::Index n = data.x.rows();
  const Eigen::Index d = data.x.cols();
  f->z = (data.x.array().rowwise() / theta.length_scales.transpose().array()).matrix().transpose();
  const double sf2 = theta.signal_sd * theta.signal_sd;
  const double sn2 = theta.noise_sd * theta.noise_sd;
  // K_y, lower triangle (the factorisation reads only that part).
  f->l.resize(n, n);
  for (Eigen::Index j = 0; j < n; ++j) {
    const double* zj = f->z.col(j).data();
    f->l(j, j) = sf2 + data.se(j) * data.se(j) + sn2;
    for (Eigen::Index i = j + 1; i < n; ++i) {
      const double* zi = f->z.col(i).data();
      double r2 = 0.0;
      for (Eigen::Index c = 0; c < d; ++c) r2 += (zi[c] - zj[c]) * (zi[c] - zj[c]);
      f->l(i, j) = Matern52(sf2, std::sqrt(r2));
    }
  }
  Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>, Eigen::Lower> llt(f->l);
  if (llt.info() != Eigen::Success || !f->l.diagonal().allFinite() ||
      (f->l.diagonal().array() <= 0.0).any()) {
    return Status::FailedPrecondition(
        "the perception model's covariance K + diag(se^2 + noise_sd^2) is not positive definite "
        "at these hyperparameters");
  }
  f->l.triangularView<Eigen::StrictlyUpper>().setZero();
  return Status::Ok();
}

void SetMean(const PerceptionData& data, double mean, Factorization* f) {
  const Eigen::VectorXd r = data.y.array() - mean;
  Eigen::VectorXd w = r;
  f->l.triangularView<Eigen::Lower>().solveInPlace(w);  // L⁻¹ r
  f->alpha = w;
  f->l.triangularView<Eigen::Lower>().transpose().solveInPlace(f->alpha);  // L⁻ᵀ L⁻¹ r
  const double log_det_half = f->l.diagonal().array().log().sum();
  f->log_marginal_likelihood = -0.5 * w.squaredNorm() - log_det_half -
                               0.5 * static_cast<double>(r.size()) * kLog2Pi;  // eq. 2.30
}

double BestMean(const PerceptionData& data, const Factorization& f, double lo, double hi) {
  Eigen::VectorXd u = Eigen::VectorXd::Ones(data.y.size());
  Eigen::VectorXd w = data.y;
  f.l.triangularView<Eigen::Lower>().solveInPlace(u);
  f.l.triangularView<Eigen::Lower>().solveInPlace(w);
  return std::clamp(u.dot(w) / u.squaredNorm(), lo, hi);
}

Result<Factorization> Factorize(const PerceptionData& data, const GpHyperparameters& theta) {
  Factorization f;
  if (Status s = FactorCovariance(data, theta, &f); !s.ok()) return Unexpected(s);
  SetMean(data, theta.mean, &f);
  return f;
}

Eigen::MatrixXd InverseOfLower(const Eigen::MatrixXd& l) {
  Eigen::MatrixXd inv = Eigen::MatrixXd::Identity(l.rows(), l.cols());
  l.triangularView<Eigen::Lower>().solveInPlace(inv);
  return inv;
}

}  // namespace perception_internal

struct PerceptionModel::Impl {
  PerceptionData data;
  GpHyperparameters theta;
  Factorization f;
  double signal_variance = 0.0;
};

Result<PerceptionModel> PerceptionModel::Condition(PerceptionData data,
                                                   const GpHyperparameters& theta) {
  if (Status s = data.Validate(); !s.ok()) return Unexpected(s);
  if (Status s = theta.Validate(static_cast<int>(data.x.cols())); !s.ok()) return Unexpected(s);
  Result<Factorization> f = perception_internal::Factorize(data, theta);
  if (!f) return Unexpected(f.error());
  auto impl = std::make_shared<Impl>();
  impl->data = std::move(data);
  impl->theta = theta;
  impl->f = std::move(*f);
  impl->signal_variance = theta.signal_sd * theta.signal_sd;
  return PerceptionModel(std::move(impl));
}

int PerceptionModel::size() const { return static_cast<int>(impl_->data.x.rows()); }
int PerceptionModel::dim() const { return static_cast<int>(impl_->data.x.cols()); }
const PerceptionData& PerceptionModel::data() const { return impl_->data; }
const GpHyperparameters& PerceptionModel::hyperparameters() const { return impl_->theta; }
double PerceptionModel::log_marginal_likelihood() const { return impl_->f.log_marginal_likelihood; }
const Eigen::VectorXd& PerceptionModel::alpha() const { return impl_->f.alpha; }
const Eigen::MatrixXd& PerceptionModel::cholesky_lower() const { return impl_->f.l; }

double PerceptionModel::KernelOfDistance(double d) const {
  return Matern52(impl_->signal_variance, d);
}

double PerceptionModel::ArdDistance(const double* a, const double* b) const {
  const Eigen::VectorXd& ls = impl_->theta.length_scales;
  double r2 = 0.0;
  for (Eigen::Index c = 0; c < ls.size(); ++c) {
    const double t = (a[c] - b[c]) / ls(c);
    r2 += t * t;
  }
  return std::sqrt(r2);
}

namespace {

// k(x) into `k` (resized to n): the kernel between x (scaled space) and every face.
void KernelVector(const PerceptionModel::Impl& m, const double* scaled, Eigen::VectorXd& k) {
  const Eigen::MatrixXd& z = m.f.z;
  const Eigen::Index n = z.cols();
  const Eigen::Index d = z.rows();
  const Eigen::VectorXd& ls = m.theta.length_scales;
  double zx[8];  // d ≤ 8 (PerceptionData::Validate)
  for (Eigen::Index c = 0; c < d; ++c) zx[c] = scaled[c] / ls(c);
  k.resize(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double* zi = z.col(i).data();
    double r2 = 0.0;
    for (Eigen::Index c = 0; c < d; ++c) r2 += (zi[c] - zx[c]) * (zi[c] - zx[c]);
    k(i) = Matern52(m.signal_variance, std::sqrt(r2));
  }
}

}  // namespace

PerceptionPrediction PerceptionModel::Predict(const double* scaled) const {
  // k(x) is an n-vector; one buffer per thread, grown once, so a call does not allocate
  // after the first at this size.
  thread_local Eigen::VectorXd k;
  KernelVector(*impl_, scaled, k);
  PerceptionPrediction p;
  p.mean = impl_->theta.mean + k.dot(impl_->f.alpha);
  impl_->f.l.triangularView<Eigen::Lower>().solveInPlace(k);  // v = L⁻¹ k(x)
  // σ² ≥ 0 in exact arithmetic; rounding can make it slightly negative: clamp (header).
  p.sd = std::sqrt(std::max(0.0, impl_->signal_variance - k.squaredNorm()));
  return p;
}

double PerceptionModel::PredictMean(const double* scaled) const {
  const Eigen::MatrixXd& z = impl_->f.z;
  const Eigen::VectorXd& alpha = impl_->f.alpha;
  const Eigen::VectorXd& ls = impl_->theta.length_scales;
  const Eigen::Index d = z.rows();
  double zx[8];
  for (Eigen::Index c = 0; c < d; ++c) zx[c] = scaled[c] / ls(c);
  double mean = 0.0;
  for (Eigen::Index i = 0; i < z.cols(); ++i) {
    const double* zi = z.col(i).data();
    double r2 = 0.0;
    for (Eigen::Index c = 0; c < d; ++c) r2 += (zi[c] - zx[c]) * (zi[c] - zx[c]);
    mean += alpha(i) * Matern52(impl_->signal_variance, std::sqrt(r2));
  }
  return impl_->theta.mean + mean;
}

bool PerceptionModel::PredictBatch(const Eigen::MatrixXd& scaled, Eigen::VectorXd* mean,
                                   Eigen::VectorXd* sd,
                                   const std::function<bool()>& cancelled) const {
  assert(scaled.cols() == dim());
  const Eigen::Index m = scaled.rows();
  const Eigen::Index n = size();
  if (mean != nullptr) mean->resize(m);
  if (sd != nullptr) sd->resize(m);
  // Blocks of points: K* (n × block), one triangular solve per block (a matrix solve is
  // much faster than `block` vector solves).
  constexpr Eigen::Index kBlock = 256;
  Eigen::MatrixXd ks(n, std::min(kBlock, m));
  Eigen::VectorXd point(scaled.cols());
  Eigen::VectorXd k;
  for (Eigen::Index start = 0; start < m; start += kBlock) {
    if (cancelled && cancelled()) return false;
    const Eigen::Index b = std::min(kBlock, m - start);
    for (Eigen::Index j = 0; j < b; ++j) {
      point = scaled.row(start + j).transpose();
      KernelVector(*impl_, point.data(), k);
      ks.col(j) = k;
    }
    auto block = ks.leftCols(b);
    if (mean != nullptr) {
      mean->segment(start, b) = (block.transpose() * impl_->f.alpha).array() + impl_->theta.mean;
    }
    if (sd != nullptr) {
      impl_->f.l.triangularView<Eigen::Lower>().solveInPlace(block);
      for (Eigen::Index j = 0; j < b; ++j) {
        (*sd)(start + j) =
            std::sqrt(std::max(0.0, impl_->signal_variance - block.col(j).squaredNorm()));
      }
    }
  }
  return true;
}

Result<LooDiagnostics> PerceptionModel::LeaveOneOut(const std::function<bool()>& cancelled) const {
  // R&W §5.4.2, eqs. 5.10–5.12: [K_y⁻¹]_ii is the squared norm of column i of L⁻¹. Column
  // i of L⁻¹ is zero above row i, so the columns [j, j + w) are L[j:, j:]⁻¹ applied to the
  // first w unit vectors: (n − j)² w flops per block, n³/3 in all, where the whole inverse
  // from an identity right-hand side would cost n³.
  constexpr Eigen::Index kBlock = 128;
  const Eigen::MatrixXd& l = impl_->f.l;
  const Eigen::VectorXd& y = impl_->data.y;
  const Eigen::Index n = y.size();
  Eigen::VectorXd kinv_diag(n);
  Eigen::MatrixXd columns;
  for (Eigen::Index j = 0; j < n; j += kBlock) {
    if (cancelled && cancelled()) return Unexpected(Status::Unavailable("cancelled"));
    const Eigen::Index w = std::min(kBlock, n - j), m = n - j;
    columns.setZero(m, w);
    columns.topRows(w).setIdentity();
    l.bottomRightCorner(m, m).triangularView<Eigen::Lower>().solveInPlace(columns);
    kinv_diag.segment(j, w) = columns.colwise().squaredNorm().transpose();
  }
  LooDiagnostics loo;
  loo.mean = y.array() - impl_->f.alpha.array() / kinv_diag.array();
  loo.sd = kinv_diag.array().rsqrt();
  double ss = 0.0;
  int inside = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const double e = y(i) - loo.mean(i);
    ss += e * e;
    if (std::abs(e) <= 1.6448536269514722 * loo.sd(i)) ++inside;
  }
  loo.rmse = std::sqrt(ss / static_cast<double>(n));
  loo.coverage90 = static_cast<double>(inside) / static_cast<double>(n);
  return loo;
}

Result<std::vector<double>> LevelBoundaries(const std::vector<double>& bin_min,
                                            const std::vector<double>& bin_max) {
  if (bin_min.size() != bin_max.size()) {
    return Unexpected(
        Status::InvalidArgument("bin_min and bin_max must have the same size", "bins"));
  }
  if (bin_min.empty()) return Unexpected(Status::InvalidArgument("no bins", "bins"));
  for (std::size_t k = 0; k < bin_min.size(); ++k) {
    if (!std::isfinite(bin_min[k]) || !std::isfinite(bin_max[k])) {
      return Unexpected(Status::InvalidArgument("bin bounds must be finite", "bins"));
    }
    if (bin_min[k] > bin_max[k]) {
      return Unexpected(Status::InvalidArgument(
          "bin " + std::to_string(k) + " has its smallest mean above its largest", "bins"));
    }
  }
  std::vector<double> b;
  for (std::size_t k = 0; k + 1 < bin_min.size(); ++k) {
    if (bin_max[k] > bin_min[k + 1]) {
      return Unexpected(
          Status::InvalidArgument("bins " + std::to_string(k) + " and " + std::to_string(k + 1) +
                                      " overlap or are not in ascending order of their means",
                                  "bins"));
    }
    b.push_back(0.5 * (bin_max[k] + bin_min[k + 1]));  // §11: halfway between the bins
    if (b.size() > 1 && !(b[b.size() - 1] > b[b.size() - 2])) {
      return Unexpected(Status::InvalidArgument("level boundaries " + std::to_string(k - 1) +
                                                    " and " + std::to_string(k) +
                                                    " coincide (bins of a single repeated mean)",
                                                "bins"));
    }
  }
  return b;
}

double LevelConfidence(const PerceptionPrediction& p, const std::vector<double>& boundaries,
                       int level) {
  const int levels = static_cast<int>(boundaries.size()) + 1;
  assert(level >= 0 && level < levels);
  if (level < 0 || level >= levels) return 0.0;
  constexpr double kInf = std::numeric_limits<double>::infinity();
  const double lower = level == 0 ? -kInf : boundaries[static_cast<std::size_t>(level - 1)];
  const double upper = level == levels - 1 ? kInf : boundaries[static_cast<std::size_t>(level)];
  if (!(p.sd > 0.0)) return (p.mean >= lower && p.mean < upper) ? 1.0 : 0.0;
  return NormalMass((lower - p.mean) / p.sd, (upper - p.mean) / p.sd);  // §11, eq. conf
}

}  // namespace smiled
