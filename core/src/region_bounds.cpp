// Certified bounds of the GP posterior and of the level confidence over boxes of scaled
// space (smiled/region.h, "Certified bounds"). The region cover is exact only if these are
// never violated, so each step carries its proof.
#include <algorithm>
#include <cmath>
#include <limits>

#include "smiled/region.h"

namespace smiled {

namespace {

constexpr double kEps = std::numeric_limits<double>::epsilon();
constexpr double kInf = std::numeric_limits<double>::infinity();
// Relative widening of computed distances (a handful of ulps, generously).
constexpr double kWiden = 1e-12;
// Slack of the confidence bounds: Φ through erfc is accurate to a few ulps, so two computed
// values of confidence at the same (μ, σ) differ by far less than this.
constexpr double kConfidenceSlack = 1e-12;

// ρ upper bound for an ARD distance d: ρ(d)² = 2(σ_f² − k(d)) = 2σ_f² g(√5 d) with
// g(a) = 1 − (1 + a + a²/3) e^{−a}. g(0) = 0 and g'(a) = a(1 + a)e^{−a}/3 ≤ a/3 (since
// (1 + a)e^{−a} ≤ 1), so g(a) ≤ a²/6, i.e. ρ(d) ≤ σ_f √(5/3) d; also g ≤ 1, ρ ≤ √2 σ_f.
// No cancellation, unlike σ_f² − k(d) evaluated directly.
double RhoBound(double signal_sd, double d) {
  return signal_sd * std::min(std::sqrt(5.0 / 3.0) * d, std::sqrt(2.0)) * (1.0 + kWiden);
}

double Square(double v) { return v * v; }

// Matérn 5/2 in ARD units, σ_f = 1: φ(r) = (1 + a + a²/3) e^{−a}, a = √5 r, and
// φ'(r)/r = −(5/3)(1 + a) e^{−a} (no singularity at r = 0).
double PhiPrimeOverR(double r) {
  const double a = std::sqrt(5.0) * r;
  return -(5.0 / 3.0) * (1.0 + a) * std::exp(-a);
}

// Upper bound of N(r)/σ_f = ‖k_x − k_c − δ·∇k_c‖_H / σ_f for every |δ| ≤ r (ARD units):
// N²/σ_f² = E[(f(x) − f(c) − δ·∇f(c))²]/σ_f² = 2 − 2φ(r) + (5/3) r² + 2 r φ'(r)
// (stationary kernel: Cov(f(x), ∂f(c)) = −∂φ(δ), Var(∇f) = −∇²φ(0) = (5/3) I). It is
// non-decreasing in r: d/dr = 2r(5/3 + φ''(r)), φ''(r) = −(5/3)(1 + a − a²)e^{−a} ≥ −5/3
// since (1 + a − a²)e^{−a} ≤ (1 + a)e^{−a} ≤ 1. So N(h) bounds the whole box. The terms
// are O(1) and cancel to O(r⁴): 64 ε of absolute rounding margin on N².
double RemainderNorm(double r) {
  const double a = std::sqrt(5.0) * r, e = std::exp(-a);
  const double n2 =
      2.0 - 2.0 * (1.0 + a + a * a / 3.0) * e + a * a / 3.0 - (2.0 * a * a / 3.0) * (1.0 + a) * e;
  return std::sqrt(std::max(n2, 0.0) + 64.0 * kEps * (1.0 + a * a)) * (1.0 + kWiden);
}

}  // namespace

PosteriorBoxBounds::PosteriorBoxBounds(std::shared_ptr<const PerceptionModel> model)
    : model_(std::move(model)) {
  const PerceptionModel& m = *model_;
  n_ = m.size();
  dim_ = m.dim();
  const GpHyperparameters& th = m.hyperparameters();
  const auto d = static_cast<std::size_t>(dim_);
  inv_length_.resize(d);
  for (std::size_t k = 0; k < d; ++k) {
    inv_length_[k] = 1.0 / th.length_scales(static_cast<Eigen::Index>(k));
  }
  const Eigen::MatrixXd& x = m.data().x;
  points_.resize(static_cast<std::size_t>(n_) * d);
  for (int i = 0; i < n_; ++i) {
    for (std::size_t k = 0; k < d; ++k) {
      points_[static_cast<std::size_t>(i) * d + k] =
          x(i, static_cast<Eigen::Index>(k)) * inv_length_[k];
    }
  }
  signal_var_ = m.KernelOfDistance(0.0);
  const Eigen::VectorXd& alpha = m.alpha();
  const double abs_alpha = alpha.cwiseAbs().sum();
  const double n = static_cast<double>(n_);
  // A computed μ(x) = μ0 + Σ α_i k_i sums n terms, each |α_i k_i| ≤ |α_i| σ_f², whose kernel
  // values are themselves accurate to ~20 ulps relative (the ARD distance to a few ulps, and
  // |k'(d)| d ≤ σ_f²): the sum's error is ≤ (n + 20) ε (|μ0| + σ_f² Σ|α_i|) (Higham §4.2).
  // Twice that, plus an absolute floor.
  mean_margin_ = (4.0 * n + 64.0) * kEps * (std::abs(th.mean) + signal_var_ * abs_alpha) + 1e-300;
  // ‖μ − μ0‖_H² = αᵀKα for the computed α (the function Predict evaluates, up to the margin
  // above), with K evaluated to the same relative accuracy per entry.
  // (Distances from the ARD-scaled copies; they agree with ArdDistance to a few ulps.)
  double q = 0.0;
  for (int i = 0; i < n_; ++i) {
    const double* pi = points_.data() + static_cast<std::size_t>(i) * d;
    double row = 0.5 * alpha(i) * signal_var_;
    for (int j = i + 1; j < n_; ++j) {
      const double* pj = points_.data() + static_cast<std::size_t>(j) * d;
      double s2 = 0.0;
      for (std::size_t k = 0; k < d; ++k) s2 += Square(pi[k] - pj[k]);
      row += alpha(j) * m.KernelOfDistance(std::sqrt(s2));
    }
    q += 2.0 * alpha(i) * row;
  }
  q += (4.0 * n * n + 64.0) * kEps * signal_var_ * abs_alpha * abs_alpha;
  rkhs_norm_ = std::sqrt(std::max(q, 0.0)) * (1.0 + kWiden);
  // σ²(x) = σ_f² − ‖v‖², L v = k(x): the Cholesky factor and the forward substitution are
  // backward stable (Higham Thms 10.3, 8.5), so the relative error of v is at most about
  // n ε cond(L), cond(L)² = cond(K_y) ≤ (n σ_f² + max D) / min D with D_i = s_i² + σ_n² (K_y's
  // eigenvalues lie in [min D, n σ_f² + max D]). ‖v‖² ≤ σ_f², so the absolute error of the
  // computed σ² is ≲ 2 n ε cond(L) σ_f²; we take 8 n ε cond(L) σ_f², and ≥ 1e-12 σ_f².
  const Eigen::VectorXd& se = m.data().se;
  const double nugget = Square(th.noise_sd);
  double dmin = kInf, dmax = 0.0;
  for (int i = 0; i < n_; ++i) {
    const double di = Square(se(i)) + nugget;
    dmin = std::min(dmin, di);
    dmax = std::max(dmax, di);
  }
  const double cond_l = std::sqrt((n * signal_var_ + dmax) / dmin);
  var_margin_ = std::max(1e-12, 8.0 * n * kEps * cond_l) * signal_var_;
  // w = L⁻ᵀ L⁻¹ k: two solves, relative error ≲ 2 n ε cond(L)² (in norm); 8×, ≥ 1e-12.
  solve_rel_ = std::max(1e-12, 16.0 * n * kEps * cond_l * cond_l);
}

double PosteriorBoxBounds::HalfDiagonal(const double* lo, const double* hi, double* centre) const {
  double h2 = 0.0;
  for (int k = 0; k < dim_; ++k) {
    centre[k] = 0.5 * (lo[k] + hi[k]);
    // The largest distance from the centre to a point of the box is to a corner.
    const double half =
        std::max(hi[k] - centre[k], centre[k] - lo[k]) * inv_length_[static_cast<std::size_t>(k)];
    h2 += half * half;
  }
  return std::sqrt(h2) * (1.0 + kWiden);
}

double PosteriorBoxBounds::LinearSpan(const double* grad, const double* lo,
                                      const double* hi) const {
  double span = 0.0;
  for (int k = 0; k < dim_; ++k) span += std::abs(grad[k]) * 0.5 * (hi[k] - lo[k]);
  return span * (1.0 + kWiden);
}

PosteriorBoxBounds::MeanExpansion PosteriorBoxBounds::ExpandMean(const double* lo,
                                                                 const double* hi) const {
  const PerceptionModel& m = *model_;
  const auto d = static_cast<std::size_t>(dim_);
  MeanExpansion e;
  double grad_abs[8] = {0}, cs[8];
  const double h = HalfDiagonal(lo, hi, e.centre);
  for (std::size_t k = 0; k < d; ++k) cs[k] = e.centre[k] * inv_length_[k];
  // μ(c) and the exact gradient ∂μ/∂x_k = Σ α_i σ_f² (φ'(r_i)/r_i) (c̃_k − x̃_ik) / ℓ_k
  // (tildes: ARD units), with the sums of absolute terms for their rounding margins.
  const Eigen::VectorXd& alpha = m.alpha();
  e.mean = m.hyperparameters().mean;
  for (int i = 0; i < n_; ++i) {
    const double* p = points_.data() + static_cast<std::size_t>(i) * d;
    double r2 = 0.0;
    for (std::size_t k = 0; k < d; ++k) r2 += Square(cs[k] - p[k]);
    const double r = std::sqrt(r2);
    e.mean += alpha(i) * m.KernelOfDistance(r);
    const double f = alpha(i) * signal_var_ * PhiPrimeOverR(r);
    for (std::size_t k = 0; k < d; ++k) {
      const double t = f * (cs[k] - p[k]) * inv_length_[k];
      e.grad[k] += t;
      grad_abs[k] += std::abs(t);
    }
  }
  // Second order: μ(x) = μ(c) + ∇μ(c)·δ + ⟨g, k_x − k_c − δ·∇k_c⟩_H, |⟨…⟩| ≤ ‖g‖_H N(r).
  // Margins: μ(c) and the computed μ(x) each err by ≤ mean_margin_; the gradient's
  // components by ≤ (4n + 64) ε Σ|terms|.
  const double n = static_cast<double>(n_);
  const double signal_sd = std::sqrt(signal_var_);
  e.remainder = rkhs_norm_ * signal_sd * RemainderNorm(h) +
                (4.0 * n + 64.0) * kEps * LinearSpan(grad_abs, lo, hi) + 2.0 * mean_margin_;
  // First order: |μ(x) − μ(c)| ≤ ‖g‖_H ρ(r).
  e.radius = rkhs_norm_ * RhoBound(signal_sd, h) + 2.0 * mean_margin_;
  return e;
}

Interval PosteriorBoxBounds::MeanOver(const MeanExpansion& e, const double* lo,
                                      const double* hi) const {
  // The exact range of the linear part over the sub-box, widened for its rounding.
  double dlo = 0.0, dhi = 0.0, mag = 0.0;
  for (int k = 0; k < dim_; ++k) {
    const double a = e.grad[k] * (lo[k] - e.centre[k]), b = e.grad[k] * (hi[k] - e.centre[k]);
    dlo += std::min(a, b);
    dhi += std::max(a, b);
    mag += std::max(std::abs(a), std::abs(b));
  }
  const double slack = 8.0 * kEps * (mag + std::abs(e.mean));
  Interval r{e.mean + dlo - e.remainder - slack, e.mean + dhi + e.remainder + slack};
  r.lo = std::max(r.lo, e.mean - e.radius);
  r.hi = std::min(r.hi, e.mean + e.radius);
  return r;
}

Interval PosteriorBoxBounds::Mean(const double* lo, const double* hi) const {
  return MeanOver(ExpandMean(lo, hi), lo, hi);
}

Interval PosteriorBoxBounds::SdAround(double sd_centre, const double* lo, const double* hi) const {
  double centre[8];
  const double signal_sd = std::sqrt(signal_var_);
  const double rho = RhoBound(signal_sd, HalfDiagonal(lo, hi, centre));
  // Computed σ² is within var_margin_ of the exact σ² (at c and at x); the exact σ is
  // 1-Lipschitz in ρ: ‖(I − P) f(x)‖ − ‖(I − P) f(c)‖ ≤ ‖f(x) − f(c)‖_{L²} = ρ(x, c), P the
  // orthogonal projection on the span of the observations.
  const double exact_c_lo = std::sqrt(std::max(Square(sd_centre) - var_margin_, 0.0));
  const double exact_c_hi = std::sqrt(Square(sd_centre) + var_margin_);
  const double exact_lo = std::max(exact_c_lo - rho, 0.0);
  const double exact_hi = exact_c_hi + rho;
  Interval r;
  r.lo = std::sqrt(std::max(Square(exact_lo) - var_margin_, 0.0)) * (1.0 - kWiden);
  r.hi = std::min(std::sqrt(Square(exact_hi) + var_margin_), signal_sd) * (1.0 + kWiden);
  return r;
}

Interval PosteriorBoxBounds::Sd(const double* lo, const double* hi, double* sd_centre) const {
  double box[16];
  std::copy(lo, lo + dim_, box);
  std::copy(hi, hi + dim_, box + dim_);
  Interval r;
  SdMany(1, box, &r, sd_centre);
  return r;
}

void PosteriorBoxBounds::SdMany(std::size_t count, const double* boxes, Interval* out,
                                double* sd_centre) const {
  const PerceptionModel& m = *model_;
  const auto d = static_cast<std::size_t>(dim_);
  const auto cols = static_cast<Eigen::Index>(count);
  // Centres in ARD units, one column per box; K_c and the kernel's radial derivative.
  Eigen::MatrixXd cs(dim_, cols), kc(n_, cols), dk(n_, cols);
  Eigen::VectorXd half_diagonal(cols);
  for (Eigen::Index j = 0; j < cols; ++j) {
    const double* lo = boxes + 2 * d * static_cast<std::size_t>(j);
    double centre[8];
    half_diagonal(j) = HalfDiagonal(lo, lo + d, centre);
    for (std::size_t k = 0; k < d; ++k) {
      cs(static_cast<Eigen::Index>(k), j) = centre[k] * inv_length_[k];
    }
    for (int i = 0; i < n_; ++i) {
      const double* p = points_.data() + static_cast<std::size_t>(i) * d;
      double r2 = 0.0;
      for (std::size_t k = 0; k < d; ++k) r2 += Square(cs(static_cast<Eigen::Index>(k), j) - p[k]);
      kc(i, j) = m.KernelOfDistance(std::sqrt(r2));
      dk(i, j) = signal_var_ * PhiPrimeOverR(std::sqrt(r2));
    }
  }
  // σ²(c) = σ_f² − ‖v‖², V = L⁻¹ K_c; W = L⁻ᵀ V = K_y⁻¹ K_c (two matrix solves: the same
  // backward-error bound per column as two vector solves, Higham §8.3, at BLAS-3 speed);
  // ∂σ²/∂x_k (c) = −2 Σ_i w_i ∂k(c, x_i)/∂x_k.
  const Eigen::MatrixXd& l = m.cholesky_lower();
  l.triangularView<Eigen::Lower>().solveInPlace(kc);  // kc is now V
  Eigen::MatrixXd w = kc;
  l.transpose().triangularView<Eigen::Upper>().solveInPlace(w);
  for (Eigen::Index j = 0; j < cols; ++j) {
    const double* lo = boxes + 2 * d * static_cast<std::size_t>(j);
    const double* hi = lo + d;
    double grad[8] = {0}, gnorm2[8] = {0};
    const double var_c = std::max(signal_var_ - kc.col(j).squaredNorm(), 0.0);
    for (int i = 0; i < n_; ++i) {
      const double* p = points_.data() + static_cast<std::size_t>(i) * d;
      for (std::size_t k = 0; k < d; ++k) {
        const double dki = dk(i, j) * (cs(static_cast<Eigen::Index>(k), j) - p[k]) * inv_length_[k];
        grad[k] += -2.0 * w(i, j) * dki;
        gnorm2[k] += Square(dki);
      }
    }
    // Rounding of the gradient: ‖δw‖ ≤ solve_rel_ ‖w‖, so |δ grad_k| ≤ 2 solve_rel_ ‖w‖ ‖∂_k k‖.
    double gerr[8];
    const double wnorm = w.col(j).norm();
    for (std::size_t k = 0; k < d; ++k) gerr[k] = 2.0 * solve_rel_ * wnorm * std::sqrt(gnorm2[k]);
    const double span = LinearSpan(grad, lo, hi) + LinearSpan(gerr, lo, hi);
    const double h = half_diagonal(j);
    // σ²(c) + ∇σ²(c)·δ + δᵀΣ∇δ with 0 ≤ δᵀΣ∇δ ≤ (5/3) σ_f² r²; computed σ²(c) ± var_margin_.
    const double q_lo = var_c - var_margin_ - span;
    const double q_hi = var_c + var_margin_ + span + (5.0 / 3.0) * signal_var_ * Square(h);
    const double signal_sd = std::sqrt(signal_var_);
    const double rem = signal_sd * RemainderNorm(h);
    const double exact_lo = std::max(std::sqrt(std::max(q_lo, 0.0)) - rem, 0.0);
    const double exact_hi = std::sqrt(q_hi) + rem;
    // The computed σ(x) is within var_margin_ of the exact one, in σ².
    Interval r;
    r.lo = std::sqrt(std::max(Square(exact_lo) - var_margin_, 0.0)) * (1.0 - kWiden);
    r.hi = std::min(std::sqrt(Square(exact_hi) + var_margin_), signal_sd) * (1.0 + kWiden);
    const double sdc = std::sqrt(var_c);
    const Interval first = SdAround(sdc, lo, hi);
    r.lo = std::max(r.lo, first.lo);
    r.hi = std::min(r.hi, first.hi);
    out[j] = r;
    if (sd_centre != nullptr) sd_centre[j] = sdc;
  }
}

namespace {

// confidence at σ = 0, the limit σ → 0+ and the indicator of perception.h both: `lower`
// gives a value ≤ both (1 only strictly inside), else ≥ both (1 on the closed interval).
double ZeroSdConfidence(double mu, double a, double b, bool lower) {
  return lower ? (a < mu && mu < b ? 1.0 : 0.0) : (a <= mu && mu <= b ? 1.0 : 0.0);
}

double ConfidenceAt(double mu, double sd, const std::vector<double>& boundaries, int level,
                    double a, double b, bool lower) {
  if (!(sd > 0.0)) return ZeroSdConfidence(mu, a, b, lower);
  return LevelConfidence(PerceptionPrediction{mu, sd}, boundaries, level);
}

}  // namespace

Interval BoundLevelConfidence(Interval mean, Interval sd, const std::vector<double>& boundaries,
                              int level) {
  const auto lv = static_cast<std::size_t>(level);
  const double a = level > 0 ? boundaries[lv - 1] : -kInf;
  const double b = lv < boundaries.size() ? boundaries[lv] : kInf;
  if (a == -kInf && b == kInf) return {1.0, 1.0};
  // Minimum: for fixed σ, confidence is unimodal in μ (∂/∂μ ∝ φ((a−μ)/σ) − φ((b−μ)/σ), > 0
  // below the midpoint, < 0 above), so the minimum over [μlo, μhi] is at an end. For fixed
  // μ inside [a, b] it is non-increasing in σ (∂/∂σ = ((a−μ)φ_a − (b−μ)φ_b)/σ² ≤ 0); for μ
  // outside, say u = μ − b > 0, v = μ − a > u, ∂/∂σ ∝ u − v e^{−(v²−u²)/2σ²}, which changes
  // sign once, from + to −: rising, then falling. Either way the minimum is at σlo or σhi.
  double lo = 1.0;
  for (double mu : {mean.lo, mean.hi}) {
    for (double s : {sd.lo, sd.hi}) {
      lo = std::min(lo, ConfidenceAt(mu, s, boundaries, level, a, b, true));
    }
  }
  // Maximum: the same μ* = the point of [μlo, μhi] nearest the midpoint maximises over μ for
  // every σ; then over σ: at σlo when μ* ∈ [a, b] (non-increasing), else at the stationary
  // point σ*² = (v² − u²) / (2 ln(v/u)) clamped to [σlo, σhi] (rising, then falling; σhi
  // for a one-sided level, where it only rises). The ends are evaluated too, for safety.
  const double mid = a == -kInf ? -kInf : b == kInf ? kInf : 0.5 * (a + b);
  const double mu = std::clamp(mid, mean.lo, mean.hi);
  double hi = 0.0;
  if (a <= mu && mu <= b) {
    hi = sd.lo > 0.0 ? ConfidenceAt(mu, sd.lo, boundaries, level, a, b, false) : 1.0;
  } else {
    hi = std::max(ConfidenceAt(mu, sd.lo, boundaries, level, a, b, false),
                  ConfidenceAt(mu, sd.hi, boundaries, level, a, b, false));
    if (a != -kInf && b != kInf) {
      const double u = mu > b ? mu - b : a - mu;
      const double v = mu > b ? mu - a : b - mu;
      const double star = std::sqrt((v * v - u * u) / (2.0 * std::log(v / u)));
      if (std::isfinite(star)) {
        hi = std::max(
            hi, ConfidenceAt(mu, std::clamp(star, sd.lo, sd.hi), boundaries, level, a, b, false));
      }
    }
  }
  return {std::clamp(lo - kConfidenceSlack, 0.0, 1.0), std::clamp(hi + kConfidenceSlack, 0.0, 1.0)};
}

MeanBands ConfidenceBands(Interval range, Interval sd, const std::vector<double>& boundaries,
                          int level, double c) {
  const auto lv = static_cast<std::size_t>(level);
  const double a = level > 0 ? boundaries[lv - 1] : -kInf;
  const double b = lv < boundaries.size() ? boundaries[lv] : kInf;
  const double mid = a == -kInf ? -kInf : b == kInf ? kInf : 0.5 * (a + b);
  const double centre = std::clamp(mid, range.lo, range.hi);
  // Certainly in: lower bound ≥ c with room for the rounding of a computed confidence.
  auto in = [&](double mu) {
    return BoundLevelConfidence({mu, mu}, sd, boundaries, level).lo >= c + 2.0 * kConfidenceSlack;
  };
  auto out = [&](double mu) {
    return BoundLevelConfidence({mu, mu}, sd, boundaries, level).hi < c;
  };
  // Bisection (14 steps) between `from`, where pred holds, and `end`, assuming the set
  // where it holds is an interval around `from`: {last point where pred holds, first point
  // where it fails}; both are points where pred was evaluated ({end, NaN} if it holds there).
  auto reach = [](double from, double end, auto pred) {
    if (pred(end)) return Interval{end, std::numeric_limits<double>::quiet_NaN()};
    double good = from, bad = end;
    for (int i = 0; i < 14; ++i) {
      const double m = 0.5 * (good + bad);
      (pred(m) ? good : bad) = m;
    }
    return Interval{good, bad};
  };
  MeanBands bands;
  if (in(centre)) {
    bands.in = {reach(centre, range.lo, in).lo, reach(centre, range.hi, in).lo};
  } else {
    bands.in = {1.0, 0.0};  // empty
  }
  if (out(centre)) {
    bands.out = {kInf, -kInf};  // every μ of the range is out
  } else {
    // A verified out point on each side: every μ beyond it is out too (the possible set
    // is an interval around the midpoint).
    auto not_out = [&](double mu) { return !out(mu); };
    const double l = reach(centre, range.lo, not_out).hi, r = reach(centre, range.hi, not_out).hi;
    bands.out.lo = std::isnan(l) ? -kInf : l;
    bands.out.hi = std::isnan(r) ? kInf : r;
  }
  return bands;
}

}  // namespace smiled
