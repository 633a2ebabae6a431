// smiled/perception.h — the perception model: a Gaussian-process regression of a face's
// mean quality rating over the scaled facial space (DESIGN §11, beyond the report).
//
// Data (the used faces of one model version): x_i in the scaled space of §4, y_i the face's
// mean quality, s_i its standard error (known noise). Model:
//
//   f ~ GP(μ0, k),  k(x, x') = σ_f² (1 + √5 d + 5 d²/3) exp(−√5 d),
//   d = ‖(x − x') / ℓ‖ (one length scale per feature: Matérn 5/2, ARD)      (§11, eq. kernel)
//   y_i = f(x_i) + ε_i,  ε_i ~ N(0, s_i² + σ_n²)                           (§11, eq. noise)
//
// θ = (ℓ_1..d, σ_f, σ_n, μ0) maximises the log marginal likelihood
//
//   log p(y | θ) = −½ (y − μ0)ᵀ K_y⁻¹ (y − μ0) − ½ log |K_y| − (n/2) log 2π,
//   K_y = K + diag(s² + σ_n²)                                              (R&W eq. 2.30)
//
// over the box of FitOptions, with L-BFGS-B (LBFGSpp's LBFGSBSolver) on analytic
// gradients, in log space for ℓ, σ_f, σ_n, from a fixed list of starts (deterministic).
// μ0 is profiled out: for given (ℓ, σ_f, σ_n) log p is a concave quadratic in μ0, whose
// maximiser 1ᵀK_y⁻¹y / 1ᵀK_y⁻¹1 (clamped into its bounds) is used, so L-BFGS-B runs on
// (log ℓ, log σ_f, log σ_n) only; the optimum is the same (max over μ0 commutes).
// The posterior of the latent mean at x (R&W eqs. 2.25–2.26), with L = chol(K_y):
//
//   μ(x) = μ0 + k(x)ᵀ α,  α = K_y⁻¹ (y − μ0);   σ²(x) = σ_f² − ‖L⁻¹ k(x)‖²    (§11)
//
// σ²(x) is clamped at 0 when rounding makes it negative (it is ≥ 0 in exact arithmetic).
//
// Levels (§11): boundaries halfway between neighbouring bins, b_k = (upper_k + lower_{k+1})/2
// (upper_k = the largest face mean of bin k, lower_{k+1} the smallest of bin k+1); level k
// is the interval [b_{k−1}, b_k), open-ended at both ends, and
//
//   confidence(x, k) = Φ((b_k − μ(x)) / σ(x)) − Φ((b_{k−1} − μ(x)) / σ(x))   (§11, eq. conf)
//
// (the indicator of μ(x) ∈ [b_{k−1}, b_k) when σ(x) = 0).
//
// Leave-one-out diagnostics in closed form (R&W §5.4.2, eqs. 5.10–5.12), for the noisy
// observation y_i: μ_−i = y_i − [K_y⁻¹(y − μ0)]_i / [K_y⁻¹]_ii, σ²_−i = 1 / [K_y⁻¹]_ii
// (θ, μ0 included, held at the fitted values; [K_y⁻¹]_ii from L⁻¹, O(n³)).
//
// Thread-safety: PerceptionModel is immutable after construction; every const method may be
// called from any number of threads at once.
#ifndef SMILED_PERCEPTION_H_
#define SMILED_PERCEPTION_H_

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "smiled/status.h"

namespace smiled {

// What the model is fitted on. Rows of `x` are faces (scaled space), one column per feature.
struct PerceptionData {
  Eigen::MatrixXd x;   // n × d, scaled space
  Eigen::VectorXd y;   // n face mean ratings
  Eigen::VectorXd se;  // n standard errors of those means (≥ 0, finite)

  // InvalidArgument naming the field ("x", "y", "se"): sizes, finite values, n ≥ 1,
  // d in [1, 8], se ≥ 0.
  Status Validate() const;
};

// θ. Length scales are in scaled units, one per feature.
struct GpHyperparameters {
  Eigen::VectorXd length_scales;  // ℓ_1..d
  double signal_sd = 1.0;         // σ_f
  double noise_sd = 1e-3;         // σ_n (the nugget, on top of each face's se)
  double mean = 0.0;              // μ0

  // InvalidArgument naming the field for non-finite or non-positive scales / sds.
  Status Validate(int dim) const;
};

struct PerceptionFitOptions {
  double min_length_scale = 0.02;  // ℓ ∈ [min, max]
  double max_length_scale = 10.0;
  double min_signal_sd = 1e-3;  // σ_f ∈ [min, max]
  double max_signal_sd = 10.0;
  double min_noise_sd = 1e-6;  // σ_n ∈ [min, max]
  double max_noise_sd = 2.0;
  // μ0 is bounded by [min(y) − (max(y) − min(y)) − 1, max(y) + (max(y) − min(y)) + 1].
  // Starts: a fixed deterministic list of this many; the best log marginal likelihood wins.
  // Range [1, 64]. Start 0 is ℓ = 0.5, σ_f = sd(y), σ_n = 0.1, μ0 = mean(y); start k ≥ 1
  // is point k of the Halton sequence (bases 2, 3, 5, …) mapped to ℓ_c ∈ [0.05, 5),
  // σ_f ∈ [sd(y)/3, 3 sd(y)) and σ_n ∈ [10⁻³ sd(y), sd(y)) log-uniformly, μ0 = mean(y);
  // each clamped into the box. sd(y) is the sample sd (1 when n = 1 or all y are equal).
  // A start whose line search fails (LBFGSpp throws) keeps the best point it evaluated,
  // and the summary's message says so.
  int starts = 6;
  int max_iterations = 200;          // L-BFGS-B iterations per start. Range [1, 10000].
  double gradient_tolerance = 1e-8;  // projected-gradient stop (LBFGSpp epsilon; the
                                     // relative test is off); also stops when −log p
                                     // changes by ≤ 1e-12 relative in one iteration
  // Cost at many faces: one likelihood evaluation is O(n³) (the Cholesky factor and K_y⁻¹
  // for the gradient), and a start takes ~50–100 of them. So the optimiser sees at most
  // `max_fit_faces` faces: when n is larger, θ is fitted on the evenly spaced subset
  // i = ⌊k n / max_fit_faces⌋ (k = 0..max_fit_faces−1) and the model is then conditioned on
  // all n faces (its log marginal likelihood is that of all n at the fitted θ). Above 500
  // faces only the first `starts_many_faces` starts are run. Ranges [8, 100000], [1, 64].
  int max_fit_faces = 256;
  int starts_many_faces = 2;
  // When set, μ0 is held at this value instead of being fitted (the comparison with
  // scikit-learn, whose prior mean is not a hyperparameter, uses it).
  std::optional<double> fixed_mean;

  Status Validate() const;
};

// The log marginal likelihood at θ and, when `gradient` is not null, its gradient with
// respect to (log ℓ_1..d, log σ_f, log σ_n, μ0) (d + 3 values). A pure function: the
// optimizer calls it and the tests check it against finite differences.
// Errors: the Validate errors; FailedPrecondition when K_y is not positive definite.
Result<double> LogMarginalLikelihood(const PerceptionData& data, const GpHyperparameters& theta,
                                     Eigen::VectorXd* gradient = nullptr);

struct PerceptionPrediction {
  double mean = 0.0;  // μ(x)
  double sd = 0.0;    // σ(x), latent (no observation noise)
};

struct LooDiagnostics {
  Eigen::VectorXd mean;     // μ_−i per face
  Eigen::VectorXd sd;       // σ_−i per face (includes the face's own noise)
  double rmse = 0.0;        // sqrt(mean((y_i − μ_−i)²))
  double coverage90 = 0.0;  // share of faces with |y_i − μ_−i| ≤ 1.6449 σ_−i
};

struct PerceptionFitSummary {
  int starts = 0;       // starts tried
  int iterations = 0;   // L-BFGS-B iterations of the starts that ended without a throw
  int evaluations = 0;  // likelihood + gradient evaluations, all starts
  int fit_faces = 0;    // faces the optimiser used (≤ max_fit_faces)
  int best_start = 0;   // index of the winning start
  std::string message;  // e.g. a start that failed and why; empty when all went well
  double seconds = 0.0;
};

class PerceptionModel {
 public:
  // Conditions the GP on `data` at fixed θ (no fitting). Errors: Validate errors;
  // FailedPrecondition when K_y is not positive definite.
  static Result<PerceptionModel> Condition(PerceptionData data, const GpHyperparameters& theta);
  // Fits θ (see the header comment), then conditions on all faces. Deterministic: the
  // same data and options give bit-identical θ. Errors: as Condition; InvalidArgument
  // naming the options field; Internal when every start failed; Unavailable ("cancelled")
  // once `cancelled` answered true. It is asked before each start, before each likelihood
  // evaluation and before the model is conditioned on all faces, so the longest stretch
  // without a check is one evaluation on the fitted subset or the final conditioning
  // (O(n³)). Empty = never cancelled; a fit that is not cancelled is the same either way.
  static Result<PerceptionModel> Fit(PerceptionData data, const PerceptionFitOptions& options = {},
                                     PerceptionFitSummary* summary = nullptr,
                                     const std::function<bool()>& cancelled = nullptr);

  int size() const;  // n
  int dim() const;   // d
  const PerceptionData& data() const;
  const GpHyperparameters& hyperparameters() const;
  double log_marginal_likelihood() const;

  // μ(x) and σ(x) at a point of scaled space (dim() doubles). k(x) is computed once and
  // shared by the mean and the variance (one O(n) kernel pass + one O(n²) triangular
  // solve). k(x) lives in a per-thread buffer: after a thread's first call at this n no
  // call allocates (a test checks it under Eigen's malloc guard).
  PerceptionPrediction Predict(const double* scaled) const;
  // μ(x) alone: O(n), no triangular solve.
  double PredictMean(const double* scaled) const;
  // Rows of `scaled` are points (dim() columns); writes one mean and sd per row (either
  // pointer may be null). Points go in blocks of 256 through one matrix triangular solve,
  // so this is faster per point than Predict; it allocates its n × 256 block.
  // `cancelled`, when given, is asked before each block; false (the outputs incomplete)
  // once it answered true, else true.
  bool PredictBatch(const Eigen::MatrixXd& scaled, Eigen::VectorXd* mean, Eigen::VectorXd* sd,
                    const std::function<bool()>& cancelled = nullptr) const;

  // Closed-form leave-one-out (R&W §5.4.2) from [K_y⁻¹]_ii: O(n³/3), in blocks of 128
  // faces. `cancelled`, when given, is asked before each block; Unavailable ("cancelled")
  // once it answered true.
  Result<LooDiagnostics> LeaveOneOut(const std::function<bool()>& cancelled = nullptr) const;

  // Internals for certified bounds over boxes (the region cover): α, the lower Cholesky
  // factor L of K_y, and the kernel as a function of the ARD distance d.
  const Eigen::VectorXd& alpha() const;
  const Eigen::MatrixXd& cholesky_lower() const;
  double KernelOfDistance(double d) const;  // σ_f² (1 + √5 d + 5d²/3) e^{−√5 d}
  // The ARD distance d between two points of scaled space.
  double ArdDistance(const double* a, const double* b) const;

  struct Impl;

 private:
  explicit PerceptionModel(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}
  std::shared_ptr<const Impl> impl_;
};

// Level intervals from the bins (§11). `bin_min[k]` / `bin_max[k]` are the smallest and
// largest face mean of bin k, bins in ascending order of their means. Returns the k − 1
// boundaries b_0 < … < b_{k−2} (empty for k = 1). Errors: InvalidArgument ("bins") for
// sizes that differ, k = 0, non-finite values, a bin whose min is above its max, bins that
// overlap or are out of order (bin_max[k] > bin_min[k+1]; touching bins are fine), or
// boundaries that coincide (three or more bins of one repeated mean).
Result<std::vector<double>> LevelBoundaries(const std::vector<double>& bin_min,
                                            const std::vector<double>& bin_max);

// confidence(x, level) from the posterior at x (eq. conf); `boundaries` from
// LevelBoundaries, level in [0, boundaries.size()] (0 outside it: a programmer error,
// asserted in debug builds). The difference of Φ is taken in the tail where it does not
// cancel, so far-tail confidences keep their relative precision.
double LevelConfidence(const PerceptionPrediction& p, const std::vector<double>& boundaries,
                       int level);

}  // namespace smiled

#endif  // SMILED_PERCEPTION_H_
