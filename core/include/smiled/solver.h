// smiled/solver.h — the bounded blendshape solve (DESIGN §5).
//
// Given a rig and a facial-space target t, find weights w in a box minimising
//
//   ‖S (f(X(w)) − t)‖² + λ ‖w − w0‖²                                   (§5, eq. solve)
//
// with f the features of §2, X(w) the rig map of smiled/rig.h and S = diag(weight_i /
// scale_i) (scaled space: the caller passes each feature's scaling range). "Exact first"
// (§5): the solve first minimises the fit term alone (bounded Levenberg–Marquardt on the
// free variables, analytic Jacobian through f and X, deterministic multi-start when a
// start stalls); when λ > 0 it then walks toward w0 along the set of weights that keep the
// achieved features (projected null-space steps of the feature Jacobian, each followed by
// Gauss–Newton restoration of the fit). So a reachable target is met to
// `exact_tolerance` whatever λ is, and λ > 0 selects, among the exact solutions, a locally
// nearest one to w0; for an unreachable target it selects among the weights achieving the
// closest point found. The magnitude of λ therefore does not trade fit for closeness.
//
// Both corners (issue 20): with `both_corners` and a rig that carries mouth_corner_right,
// the fit has five residuals, S (angle_L − t_a, ext_L − t_e, dental − t_d, angle_R − t_a,
// ext_R − t_e), the right corner measured mirrored (features.h), so one facial-space target
// sets both corners (SideTargets overrides either side). The rest phase minimises
//
//   Q(w) = Σ_b c_b (w_b − w0_b)² + τ Σ_{(a,b) coupled} (w_a − w_b)²          (rest cost)
//
// (c_b = rest_costs, τ = coupling; c = 1, τ = 0 is the ‖w − w0‖² above). The smile defaults
// that use all this live in smiled/smile_defaults.h.
//
// Thread-safety: a BlendshapeSolver owns its workspace; Solve() mutates it, so use one
// solver per thread (it is cheap to copy). Solve() does not allocate.
#ifndef SMILED_SOLVER_H_
#define SMILED_SOLVER_H_

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "smiled/features.h"
#include "smiled/random.h"
#include "smiled/rig.h"
#include "smiled/status.h"

namespace smiled {

struct ShapeBounds {
  std::string name;
  double lower = 0.0;
  double upper = 1.0;
};

// The default feature scale: the ranges of the default stimulus sweep (§2), used when
// the caller has no model scaling to pass.
inline const Eigen::Vector3d kDefaultFeatureScale{24.0, 0.18, 0.24};

struct SolverOptions {
  // Blendshapes the solve may move; empty = all. The others stay at 0.
  std::vector<std::string> blendshapes;
  // Pairs moved as one variable (w_a = w_b), e.g. {"mouthSmileLeft", "mouthSmileRight"}.
  // Both names must be in the subset; a shape may be in one pair at most.
  std::vector<std::pair<std::string, std::string>> symmetric;
  // λ ≥ 0. 0: any exact solution (the one reached from w0); > 0: the exact solution
  // (locally) nearest to w0.
  double regularization = 0.0;
  // w0 by name (also the first start); shapes not named are 0.
  std::vector<std::pair<std::string, double>> rest_weights;
  // Per-shape rest cost c_b > 0 of the rest cost Q (header comment); shapes not named 1.
  std::vector<std::pair<std::string, double>> rest_costs;
  // Pairs softly tied in the rest phase: Q adds coupling · (w_a − w_b)². Both names must be
  // in the subset; a shape may be in one pair of `symmetric` or `coupled` at most. Unlike
  // `symmetric`, the fit may still move them apart (an asymmetric rig needs that).
  std::vector<std::pair<std::string, std::string>> coupled;
  double coupling = 0.0;  // τ ≥ 0
  // Fit both corners (five residuals, header comment) when the rig has mouth_corner_right;
  // a rig without it solves on the left corner alone, as with false.
  bool both_corners = false;
  // Per-shape box; shapes not named get [0, 1]. A tied pair gets the intersection.
  std::vector<ShapeBounds> bounds;
  // Residual i = feature_weights_i · (f_i − t_i) / feature_scale_i ("scaled units").
  Eigen::Vector3d feature_scale = kDefaultFeatureScale;
  Eigen::Vector3d feature_weights = Eigen::Vector3d::Ones();
  // Iteration cap per start and per phase.
  int max_iterations = 100;
  // Starts tried until one reaches the target: w0, the box centre, then seeded uniform
  // points (deterministic: the same options and target give the same answer).
  int max_starts = 6;
  std::uint64_t seed = 0x5eedULL;
  // Converged when max_i |residual_i| <= exact_tolerance.
  double exact_tolerance = 1e-10;
  // `reachable` when the final max_i |residual_i| <= reachable_tolerance.
  double reachable_tolerance = 1e-6;
  // Stationary when the projected gradient's max-norm is <= this (a closest point).
  double gradient_tolerance = 1e-13;
  // Stop when a step is shorter than step_tolerance · (|z| + step_tolerance).
  double step_tolerance = 1e-12;
  // The rest phase solves each linearisation's bounded problem exactly (solver_rest.cpp
  // RestStepDual; coupled pairs too), holding and releasing bounds as the multipliers say.
  // false: the chained ratio test, which only adds bounds (the solve before issue 17, kept
  // so the two can be compared).
  bool rest_release = true;

  Status Validate() const;
};

enum class SolverTermination {
  kConverged,           // the target is met to exact_tolerance
  kGradientTolerance,   // a stationary point of the fit: the closest point found
  kStepTolerance,       // steps became negligible before either of the above
  kMaxIterations,       // the iteration cap was hit
  kDegenerateGeometry,  // the features are undefined at the start (e.g. IPD = 0)
  kInvalidTarget,       // the target is not finite
};

// "converged", "gradient_tolerance", "step_tolerance", "max_iterations",
// "degenerate_geometry", "invalid_target".
std::string_view SolverTerminationName(SolverTermination termination);

// A per-side target: replaces the facial-space target's angle and extension at one corner.
struct CornerTarget {
  double lip_corner_angle = 0.0;      // degrees, mirrored for the right corner
  double lip_corner_extension = 0.0;  // / IPD
};
// Optional per-side targets of one solve (the animation work). Only used when the solve fits
// both corners (SolverOptions::both_corners on a rig with mouth_corner_right), except `left`,
// which always replaces the left corner's angle and extension.
struct SideTargets {
  std::optional<CornerTarget> left;
  std::optional<CornerTarget> right;
};

// How hard a solve tries. kFull: as the header comment says. kScreen: when no start comes
// within reachable_tolerance of the target, stop there (no escape sweep, no rest phase; the
// summary holds the best start's closest point, unpolished). A target a start does reach is
// solved in full. For a caller that only uses a solve that reaches the target (SmileSolver's
// narrower stages).
enum class SolveEffort { kFull, kScreen };

struct SolverSummary {
  Eigen::VectorXd weights;  // one per rig blendshape, in Rig::blendshapes order (inactive 0)
  FeatureVector target = FeatureVector::Zero();
  FeatureVector achieved = FeatureVector::Zero();  // the facial-space point (left corner, §2)
  // The right corner's (angle, extension, dental show), mirrored; NaN when the rig has no
  // mouth_corner_right. Reported whether or not the fit used it.
  FeatureVector achieved_right = FeatureVector::Zero();
  bool both_corners = false;  // the fit had five residuals (both corners)
  double residual = 0.0;      // ‖S (f − t)‖₂ in scaled units, over every residual fitted
  double cost = 0.0;          // ½ residual² (SciPy's least_squares cost)
  double max_scaled_error = 0.0;  // max_i |S_ii (f_i − t_i)|
  double distance_to_rest = 0.0;  // ‖w − w0‖₂ over the active shapes
  bool reachable = false;
  int iterations = 0;  // all iterations, all starts and phases
  int starts = 0;      // starts tried
  SolverTermination termination = SolverTermination::kMaxIterations;
  std::string_view message;  // human-readable, static storage
};

// The solve for one rig and one set of options, reusable over many targets.
class BlendshapeSolver {
 public:
  // INVALID_ARGUMENT for bad options or rig (field "options.…"); NOT_FOUND for a name in
  // blendshapes / symmetric / rest_weights / bounds that the rig lacks.
  static Result<BlendshapeSolver> Create(const Rig& rig, const SolverOptions& options);

  // A summary whose vectors are sized for this solver (so Solve() need not allocate).
  SolverSummary MakeSummary() const;

  // Solves for one target. Does not allocate when `summary` comes from MakeSummary() (or
  // a previous Solve()). Never fails: problems are reported in summary->termination.
  void Solve(const FeatureVector& target, SolverSummary* summary);
  // The same with per-side targets (SideTargets), and a SolveEffort.
  void Solve(const FeatureVector& target, const SideTargets& sides, SolverSummary* summary,
             SolveEffort effort = SolveEffort::kFull);
  // Whether this solver fits both corners (five residuals).
  bool both_corners() const { return num_residuals_ == 5; }
  int num_residuals() const { return num_residuals_; }

  // The solver's variables: one per active shape or tied pair ("a" or "a~b").
  int num_variables() const { return static_cast<int>(variable_names_.size()); }
  const std::vector<std::string>& variable_names() const { return variable_names_; }
  const std::vector<std::string>& blendshape_names() const { return shape_names_; }
  const Eigen::VectorXd& lower_bounds() const { return lower_; }
  const Eigen::VectorXd& upper_bounds() const { return upper_; }

  // The fit residuals S (f(X(w(z))) − t) (num_residuals(): 3, or 5 with both corners, in
  // the order of the header comment) and their Jacobian d/dz (num_residuals() ×
  // num_variables), for variables z; false when the features are undefined there.
  // (Exposed for tests.)
  bool EvaluateResiduals(const Eigen::VectorXd& z, const FeatureVector& target,
                         Eigen::VectorXd* residuals, Eigen::MatrixXd* jacobian,
                         const SideTargets& sides = {}) const;

  // The reach proof (solver_reach.cpp). When no variable moves a pupil the frame x̂, ŷ, IPD
  // (features.h) is fixed, and the in-frame coordinates y(z) = (v·x̂, v·ŷ, d·x̂, d·ŷ, and the
  // right corner's mirrored pair) are affine in z plus the correctives' products. So each
  // has an exact interval over a box, and atan2 / hypot of a rectangle enclose every fitted
  // residual, widened outward far beyond the rounding of this and of Evaluate (1e-9 of the
  // magnitudes involved).
  struct ResidualEnclosure {
    std::array<double, 5> lower{};  // the first num_residuals() entries are used
    std::array<double, 5> upper{};
  };
  // Encloses each residual over the box [lower, upper] (num_variables() entries, finite,
  // lower <= upper): every z in it where the features are defined has lower_i <= r_i(z) <=
  // upper_i. False (nothing written) when the frame is not fixed or the target not finite.
  bool EncloseResiduals(const FeatureVector& target, const SideTargets& sides,
                        const Eigen::VectorXd& lower, const Eigen::VectorXd& upper,
                        ResidualEnclosure* out) const;
  // True when no z in the solver's box has max_i |r_i(z)| <= reachable_tolerance, proven
  // either by a residual whose enclosure lies outside ±reachable_tolerance, or by a plane
  // separating the image of the box {y(z)} (a zonotope) from the convex hull of the
  // coordinates that meet the target (a small sector per corner, the disk of dental show):
  // a direction n with min n·y(z) > max n·t, found by Wolfe's minimum-norm-point iteration
  // on their difference and checked exactly on the box. Then no start can end kConverged
  // (that needs max |r_i| <= exact_tolerance <= reachable_tolerance), so a
  // SolveEffort::kScreen solve would be screened out, and its caller may skip it. False when
  // not proven (never wrong the other way). Does not allocate.
  bool ProvablyUnreachable(const FeatureVector& target, const SideTargets& sides = {}) const;

  // Active shape name → weight (the shapes of the subset, tied ones listed each).
  std::vector<std::pair<std::string, double>> NamedWeights(const SolverSummary& summary) const;

  // Bytes this solver holds on the heap (smiled/heap_bytes.h: its vectors', matrices' and
  // names' capacities; sizeof(BlendshapeSolver) not included).
  std::size_t HeapBytes() const;

 private:
  BlendshapeSolver() = default;

  // The stacked control points the features read: U, L, C, P_l, P_r, C_r (3 each).
  static constexpr int kStack = kNumPointCoordinates + 3;
  static constexpr int kStackCornerRight = kNumPointCoordinates;
  using MatrixSX = Eigen::Matrix<double, kStack, Eigen::Dynamic>;
  using VectorS = Eigen::Matrix<double, kStack, 1>;
  using Vector5 = Eigen::Matrix<double, 5, 1>;
  using Matrix5X = Eigen::Matrix<double, 5, Eigen::Dynamic>;
  // The mouth rows of a stack (U, L, C, then C_r): all the features read when the frame is
  // fixed (frame_fixed_).
  static constexpr int kMouthRows = 12;
  using VectorMouth = Eigen::Matrix<double, kMouthRows, 1>;
  static VectorMouth MouthRows(const VectorS& s);
  struct Corrective {
    int a = 0, b = 0;  // variable indices
    VectorS deltas;
    VectorMouth mouth;  // MouthRows(deltas)
  };

  // The five-entry target of a facial-space target and per-side overrides.
  static Vector5 FitTarget(const FeatureVector& target, const SideTargets& sides);
  // Features (aL, eL, d, aR, eR) at `z`, the first M residuals and, when `jac` is not null,
  // their Jacobian into its first M rows; false if undefined. M is 3 or 5.
  template <int M>
  bool Evaluate(const Eigen::VectorXd& z, const Vector5& target, Eigen::Matrix<double, M, 1>* r,
                Matrix5X* jac, Vector5* features) const;
  // Evaluate when the frame is fixed: the mouth rows only, in the frames of Create.
  template <int M>
  bool EvaluateInFrame(const Eigen::VectorXd& z, const Vector5& target,
                       Eigen::Matrix<double, M, 1>* r, Matrix5X* jac, Vector5* features) const;
  // Phase 1 from z_ (bounded LM on the fit); returns the termination and, unless that is
  // kDegenerateGeometry, the cost ½‖r‖² at the final z_ in *final_cost.
  template <int M>
  SolverTermination FitPhase(const Vector5& target, int* iterations, double* final_cost);
  // Single-variable moves of z_best_ to escape a poor closest point.
  template <int M>
  void EscapePhase(const Vector5& target, double* best_cost, SolverTermination* best,
                   int* iterations);
  // Phase 2: walk toward the rest cost's minimum keeping f(z) = target.
  template <int M>
  void RestPhase(const Vector5& target, int* iterations);
  // The rest phase's step from z_ into step_ (solver_rest.cpp): chained through the bounds
  // it meets within one linearisation (chain), or cut at the first one (*alpha_max < 1).
  template <int M>
  void RestStep(const Eigen::Matrix<double, M, 1>& r, bool chain, double* alpha_max);
  // The same step, exact: the linearised problem (singletons and coupled pairs) solved
  // through its M multipliers, from rest_y_ when warm (and into it); false when that does
  // not converge.
  template <int M>
  bool RestStepDual(const Eigen::Matrix<double, M, 1>& r, bool warm);
  // Gauss–Newton restoration of the fit at z_trial_; true when it reaches exact_tolerance,
  // with the residuals there in *r and their Jacobian in jac_trial_.
  template <int M>
  bool RestoreFit(const Vector5& target, Eigen::Matrix<double, M, 1>* r, int* iterations);
  template <int M>
  void SolveWith(const Vector5& target, SolverSummary* summary, SolveEffort effort);
  // The reach proof's data, from Create: whether the frame is fixed, its IPD, the six
  // coordinate forms at z = 0 (rows 0–5, the right pair zero without a fitted right corner;
  // row 6: the largest |coordinate| of X0), per variable and per corrective (row 6: the
  // largest |delta|). EncloseBox and Separate are the two proofs of solver_reach.cpp.
  void PrepareReachProof();
  bool EncloseBox(const Vector5& target, const Eigen::VectorXd& lower, const Eigen::VectorXd& upper,
                  ResidualEnclosure* out) const;
  bool Separate(const Vector5& target) const;
  void Clip(Eigen::VectorXd* z) const;
  // The rest cost Q(z) over the variables (header comment), and its gradient (halved).
  double RestDistance2(const Eigen::VectorXd& z) const;
  void RestGradient(const Eigen::VectorXd& z, Eigen::VectorXd* g) const;

  SolverOptions options_;
  Eigen::Vector3d up_;
  Eigen::Vector3d scale_;  // S diagonal: weight / scale
  Vector5 scale5_;         // the residual scale of the five-residual fit
  VectorS x0_;
  MatrixSX d_;  // column j: Σ ΔX_b over the shapes of variable j
  Eigen::Matrix<double, kMouthRows, Eigen::Dynamic> d_mouth_;  // MouthRows of d_'s columns
  std::vector<Corrective> correctives_;
  // metric: Σ c_b over the shapes of a variable; z0: their c-weighted mean rest weight.
  Eigen::VectorXd lower_, upper_, z0_, metric_;
  std::vector<int> coupled_variable_;  // per variable: its coupled variable or -1
  // The variables the fit can see (a nonzero column of D, or in a corrective that moves a
  // feature point) or that the rest cost couples, and the others: a dead variable's
  // Jacobian column is zero at every z (so its fit step and gradient are 0, the escape phase
  // does not move it and it comes back at clamp(z0)), and the loops over the Jacobian's
  // columns skip it. unseen_pairs_: the coupled variables the fit cannot see, whose partner
  // it cannot see either; live (the fit and the escape phase treat them as before: measured,
  // their moves restart the fit, which some closest-point solves need), they come back at
  // the pair's rest-cost minimiser over its box. dead_rest_: those rest weights
  // (PrepareDeadRest; clamp(z0) for the others).
  std::vector<int> live_, dead_, unseen_pairs_;
  Eigen::VectorXd dead_rest_;
  void PrepareDeadRest();
  double coupling_ = 0.0;
  std::vector<int> shape_variable_;  // per rig shape: variable index or -1
  std::vector<std::string> shape_names_, variable_names_;
  int num_shapes_ = 0;
  int num_residuals_ = 3;
  bool has_right_ = false;  // the rig has mouth_corner_right (x0_/d_ carry it)
  // The reach proof's data (PrepareReachProof).
  using Matrix7X = Eigen::Matrix<double, 7, Eigen::Dynamic>;
  bool frame_fixed_ = false;
  double frame_ipd_ = 0.0;
  // The fixed frame (frame_fixed_) of the left corner's features and, when frame_right_ok_,
  // of the right corner's (the pupils swapped, features.h EvaluateSideFeatures).
  FeatureFrame frame_left_, frame_right_;
  bool frame_right_ok_ = false;
  Eigen::Matrix<double, 7, 1> form0_ = Eigen::Matrix<double, 7, 1>::Zero();
  Matrix7X form_, form_corrective_;

  // Workspace (preallocated in Create).
  Eigen::VectorXd z_, z_best_, z_trial_, z_clamp_, step_, gradient_, dir_, hinv_g_;
  Matrix5X jac_, jac_trial_, w_;
  Vector5 rest_y_ = Vector5::Zero();  // the rest step's multipliers (RestStepDual)
  std::vector<unsigned char> free_, free_fit_;
  Eigen::VectorXd rest_shape_;  // w0 per rig shape
};

// One target's answer with names (the server's convenience form).
struct NamedSolution {
  std::vector<std::pair<std::string, double>> weights;  // active shapes
  FeatureVector achieved = FeatureVector::Zero();
  FeatureVector achieved_right = FeatureVector::Zero();  // NaN without a right corner
  double residual = 0.0;
  bool reachable = false;
  int iterations = 0;
  std::string termination;  // SolverTerminationName
  std::string message;
};

// Builds a solver and solves every target. INVALID_ARGUMENT ("targets[i]") for a
// non-finite target, plus the errors of BlendshapeSolver::Create.
Result<std::vector<NamedSolution>> SolveBlendshapes(const Rig& rig,
                                                    std::span<const FeatureVector> targets,
                                                    const SolverOptions& options = {});

}  // namespace smiled

#endif  // SMILED_SOLVER_H_
