// The rest phase of the blendshape solve (DESIGN §5 "λ and w0 only choose among the exact
// solutions"; solver.h): the rest cost Q, its gradient and inverse Hessian over the free
// variables, the Gauss–Newton restoration of the fit, and the null-space walk.
//
// Eigen's malloc guard is compiled in, as in solver.cpp.
#ifndef EIGEN_RUNTIME_NO_MALLOC
#define EIGEN_RUNTIME_NO_MALLOC
#endif

#include <algorithm>
#include <cmath>

#include <Eigen/Cholesky>

#include "smiled/solver.h"

namespace smiled {

double BlendshapeSolver::RestDistance2(const Eigen::VectorXd& z) const {
  double q = (z - z0_).cwiseAbs2().cwiseProduct(metric_).sum();
  if (coupling_ > 0.0) {
    for (std::size_t j = 0; j < coupled_variable_.size(); ++j) {
      const int p = coupled_variable_[j];
      if (p > static_cast<int>(j)) {
        const double d = z(static_cast<Eigen::Index>(j)) - z(p);
        q += coupling_ * d * d;
      }
    }
  }
  return q;
}

void BlendshapeSolver::RestGradient(const Eigen::VectorXd& z, Eigen::VectorXd* g) const {
  *g = metric_.cwiseProduct(z - z0_);
  for (std::size_t j = 0; j < coupled_variable_.size(); ++j) {
    const int p = coupled_variable_[j];
    const auto jj = static_cast<Eigen::Index>(j);
    if (p >= 0) (*g)(jj) += coupling_ * (z(jj) - z(p));
  }
}

// Gauss–Newton (minimum-norm, bounded) restoration of f(z_trial_) = target. On success
// *r and jac_trial_ hold the residuals and the Jacobian at z_trial_ (the rest phase's next
// linearisation, so it need not evaluate the rig again).
template <int M>
bool BlendshapeSolver::RestoreFit(const Vector5& target, Eigen::Matrix<double, M, 1>* r,
                                  int* iterations) {
  using VecM = Eigen::Matrix<double, M, 1>;
  using MatM = Eigen::Matrix<double, M, M>;
  Vector5 f;
  for (int i = 0;; ++i) {
    if (!Evaluate<M>(z_trial_, target, r, &jac_trial_, &f)) return false;
    if (r->cwiseAbs().maxCoeff() <= options_.exact_tolerance) return true;
    if (i == 8) return false;
    ++*iterations;
    MatM jjt = MatM::Zero();
    for (const int j : live_) {  // a dead variable (solver.h) does not move
      const auto col = jac_trial_.col(j).template head<M>();
      const double g = col.dot(*r);
      const bool held =
          (z_trial_(j) <= lower_(j) && g > 0.0) || (z_trial_(j) >= upper_(j) && g < 0.0);
      free_fit_[static_cast<std::size_t>(j)] = held ? 0 : 1;
      if (!held) jjt.noalias() += col * col.transpose();
    }
    const double eps = 1e-12 * std::max(jjt.trace(), 1e-300);
    const VecM y = (jjt + eps * MatM::Identity()).ldlt().solve(*r);
    for (const int j : live_) {
      if (free_fit_[static_cast<std::size_t>(j)]) {
        z_trial_(j) -= jac_trial_.col(j).template head<M>().dot(y);
      }
    }
    Clip(&z_trial_);
  }
}

// The smallest relative decrease of Q that counts as progress in the rest phase.
constexpr double kRestProgress = 1e-15;

// Phase 2 (§5 "λ and w0 only choose among the exact solutions"): projected Newton steps on
// the rest cost Q (solver.h; Hessian 2H, gradient 2g) in the null space of the feature
// Jacobian:
//   δ_F = −H_FF⁻¹ g_F − H_FF⁻¹ J_Fᵀ (J_F H_FF⁻¹ J_Fᵀ)⁻¹ (r − J_F H_FF⁻¹ g_F),
// the Newton step of Q that keeps J δ = −r (with τ = 0, H = M = diag(shapes per variable)
// and −H⁻¹g = z0 − z: the smallest M-norm change of the step toward z0); variables a bound
// stops are removed from F. Each trial point is pulled back onto f = t by RestoreFit() and
// accepted only if the fit holds to exact_tolerance and Q decreased (halving the step
// otherwise).
//
// Bounds (RestStep): the ratio test cuts the step where the first variable meets its bound.
// Alone, it meets one bound per iteration, each iteration an evaluation of the rig and a
// restoration: the all-52 regularised solve, whose rest optimum has most shapes at 0, took
// a median of 57 iterations. So a step first chains the ratio test within one
// linearisation (walk to the first bound, hold that variable, re-solve from there, until a
// full step fits the box: the primal active-set solve of the linearised problem) and falls
// back to the single cut step when the chained one does not lower Q. The chain only adds
// bounds; RestStepDual (rest_release) replaces it by the exact solve of the linearised
// bounded problem (bounds held and released as its multipliers say), without meeting the
// bounds one by one (issue 17: the all-52 solve's rest optimum holds most shapes at 0). The
// chain stays as its fallback and as the comparison (rest_release = false).
template <int M>
void BlendshapeSolver::RestStep(const Eigen::Matrix<double, M, 1>& r, bool chain,
                                double* alpha_max) {
  using VecM = Eigen::Matrix<double, M, 1>;
  using MatM = Eigen::Matrix<double, M, M>;
  const Eigen::Index k = z_.size();
  // The base of the step: z_, or the point the chain has walked to (chain), with the
  // linearised residual there.
  z_clamp_ = z_;
  VecM rb = r;
  RestGradient(z_, &dir_);
  for (Eigen::Index j = 0; j < k; ++j) {
    const bool held =
        (z_(j) <= lower_(j) && dir_(j) > 0.0) || (z_(j) >= upper_(j) && dir_(j) < 0.0);
    free_[static_cast<std::size_t>(j)] = held ? 0 : 1;
  }
  *alpha_max = 1.0;
  for (Eigen::Index pass = 0; pass <= 2 * k + 1; ++pass) {
    if (pass > 0 && chain) RestGradient(z_clamp_, &dir_);
    // H_FF⁻¹ g and the columns of W = J_F H_FF⁻¹ in one pass. H = diag(metric) +
    // τ Σ (e_a − e_b)(e_a − e_b)ᵀ: 2×2 blocks for coupled pairs, 1×1 when a member is held.
    for (Eigen::Index j = 0; j < k; ++j) {
      if (!free_[static_cast<std::size_t>(j)]) continue;
      const int p = coupled_variable_[static_cast<std::size_t>(j)];
      if (p < 0 || !free_[static_cast<std::size_t>(p)]) {
        const double h = p < 0 ? metric_(j) : metric_(j) + coupling_;
        hinv_g_(j) = dir_(j) / h;
        w_.col(j).template head<M>() = jac_.col(j).template head<M>() / h;
        continue;
      }
      const double hjj = metric_(j) + coupling_, hpp = metric_(p) + coupling_;
      const double det = hjj * hpp - coupling_ * coupling_;
      hinv_g_(j) = (hpp * dir_(j) + coupling_ * dir_(p)) / det;
      w_.col(j).template head<M>() =
          (hpp * jac_.col(j).template head<M>() + coupling_ * jac_.col(p).template head<M>()) / det;
    }
    MatM a = MatM::Zero();
    VecM b = rb;
    for (Eigen::Index j = 0; j < k; ++j) {
      if (!free_[static_cast<std::size_t>(j)]) continue;
      a.noalias() += w_.col(j).template head<M>() * jac_.col(j).template head<M>().transpose();
      b.noalias() -= hinv_g_(j) * jac_.col(j).template head<M>();
    }
    const double eps = 1e-12 * std::max(a.trace(), 1e-300);
    const VecM y = (a + eps * MatM::Identity()).ldlt().solve(b);
    bool changed = false;
    Eigen::Index blocking = -1;
    *alpha_max = 1.0;
    for (Eigen::Index j = 0; j < k; ++j) {
      if (!free_[static_cast<std::size_t>(j)]) {
        step_(j) = 0.0;
        continue;
      }
      step_(j) = -hinv_g_(j) - w_.col(j).template head<M>().dot(y);
      const double room = step_(j) < 0.0 ? z_clamp_(j) - lower_(j) : upper_(j) - z_clamp_(j);
      if (step_(j) != 0.0 && room <= 1e-12 * std::abs(step_(j))) {
        // At its bound already and pushed out: hold it there.
        z_clamp_(j) = step_(j) < 0.0 ? lower_(j) : upper_(j);
        free_[static_cast<std::size_t>(j)] = 0;
        changed = true;
      } else if (step_(j) != 0.0 && room < *alpha_max * std::abs(step_(j))) {
        *alpha_max = room / std::abs(step_(j));
        blocking = j;
      }
    }
    if (!changed && chain && blocking >= 0) {
      // Walk the linearised step to the first bound, hold that variable and go on from
      // there: the active set grows within one linearisation (no evaluation of the rig).
      for (Eigen::Index j = 0; j < k; ++j) {
        if (free_[static_cast<std::size_t>(j)]) z_clamp_(j) += *alpha_max * step_(j);
      }
      z_clamp_(blocking) = step_(blocking) < 0.0 ? lower_(blocking) : upper_(blocking);
      free_[static_cast<std::size_t>(blocking)] = 0;
      rb *= 1.0 - *alpha_max;  // J_F δ_F = −rb: the linearised residual left
      changed = true;
    }
    if (!changed) break;
  }
  // The step from z_: to the base, plus the free variables' step from there.
  for (Eigen::Index j = 0; j < k; ++j) {
    if (!free_[static_cast<std::size_t>(j)]) step_(j) = 0.0;
    step_(j) += z_clamp_(j) - z_(j);
  }
}

namespace {

// The minimiser of one coupled pair's part of the rest step's Lagrangian (RestStepDual):
//   φ(x_a, x_b) = ½[m_a (x_a − z0_a)² + m_b (x_b − z0_b)² + τ (x_a − x_b)²] + s_a x_a + s_b x_b
// over the box, s = Jᵀy. φ is strictly convex (H = [[m_a + τ, −τ], [−τ, m_b + τ]] is positive
// definite): its unconstrained minimiser when that is in the box, else the best of the four
// edges (one variable at a bound, the other the clamped 1-D minimiser given it).
struct PairPoint {
  double x[2];
  bool free[2];  // strictly inside its bounds (the dual Hessian's free structure)
};

struct PairProblem {
  double m[2], z0[2], s[2], lower[2], upper[2];
  double tau;

  double Value(const double* x) const {
    const double da = x[0] - z0[0], db = x[1] - z0[1], d = x[0] - x[1];
    return 0.5 * (m[0] * da * da + m[1] * db * db + tau * d * d) + s[0] * x[0] + s[1] * x[1];
  }

  // The minimiser without bounds: H x = q, q = m ∘ z0 − s.
  PairPoint Unbounded() const {
    const double q[2] = {m[0] * z0[0] - s[0], m[1] * z0[1] - s[1]};
    const double ha = m[0] + tau, hb = m[1] + tau;
    const double det = ha * hb - tau * tau;
    return {{(hb * q[0] + tau * q[1]) / det, (tau * q[0] + ha * q[1]) / det}, {true, true}};
  }

  PairPoint Minimise() const {
    const double h[2] = {m[0] + tau, m[1] + tau};
    const double q[2] = {m[0] * z0[0] - s[0], m[1] * z0[1] - s[1]};
    PairPoint best = Unbounded();
    bool inside = true;
    for (int i = 0; i < 2; ++i) {
      inside = inside && best.x[i] >= lower[i] && best.x[i] <= upper[i];
      best.free[i] = best.x[i] > lower[i] && best.x[i] < upper[i];
    }
    if (inside) return best;
    double best_value = 0.0;
    bool first = true;
    for (int held = 0; held < 2; ++held) {
      const int other = 1 - held;
      for (const double bound : {lower[held], upper[held]}) {
        PairPoint e;
        e.x[held] = bound;
        e.free[held] = false;
        const double v = (q[other] + tau * bound) / h[other];
        e.x[other] = std::clamp(v, lower[other], upper[other]);
        e.free[other] = v > lower[other] && v < upper[other];
        const double value = Value(e.x);
        if (first || value < best_value) {
          best = e;
          best_value = value;
          first = false;
        }
      }
    }
    return best;
  }
};

}  // namespace

void BlendshapeSolver::PrepareDeadRest() {
  dead_rest_ = z0_.cwiseMax(lower_).cwiseMin(upper_);
  for (const int j : unseen_pairs_) {
    const int p = coupled_variable_[static_cast<std::size_t>(j)];
    if (p < 0) continue;
    const PairProblem pair{{metric_(j), metric_(p)}, {z0_(j), z0_(p)},       {0.0, 0.0},
                           {lower_(j), lower_(p)},   {upper_(j), upper_(p)}, coupling_};
    dead_rest_(j) = pair.Minimise().x[0];
  }
}

// The rest step solved exactly: the linearised problem
//   min ½ (x − z0)ᵀ H (x − z0)  s.t.  J x = c (= J z − r),  lower ≤ x ≤ upper,
// H = diag(m) + τ Σ_pairs (e_a − e_b)(e_a − e_b)ᵀ (solver.h's rest cost Q, halved), solved
// through its dual in the M multipliers y. For fixed y the Lagrangian separates into
// singletons, minimised by x_j(y) = clamp(z0_j − J_jᵀ y / m_j), and coupled pairs, each a
// strictly convex 2-variable box-constrained QP (PairProblem). The dual D(y) is concave and
// piecewise quadratic with gradient J x(y) − c and Hessian −Σ J_F H_FF⁻¹ J_Fᵀ over the free
// structure (a singleton: J_j J_jᵀ / m_j; a pair with both free: its 2×2 inverse; one free:
// 1/(m + τ) on that one; none: 0), so Newton's method with a backtracking line search on D
// finds the y where J x(y) = c in a few M×M solves, however many bounds the solution holds
// (the primal active set meets them one per pass). Writes step_ = x − z; false when it does
// not converge (an empty or degenerate linearised problem).
template <int M>
bool BlendshapeSolver::RestStepDual(const Eigen::Matrix<double, M, 1>& r, bool warm) {
  using VecM = Eigen::Matrix<double, M, 1>;
  using MatM = Eigen::Matrix<double, M, M>;
  const auto pair_of = [&](Eigen::Index j) {
    return static_cast<Eigen::Index>(coupled_variable_[static_cast<std::size_t>(j)]);
  };
  // J_F H_FF⁻¹ J_Fᵀ of one pair (a, b) into *hess, by which of the two are free.
  const auto add_pair = [&](Eigen::Index a, Eigen::Index b, bool free_a, bool free_b, MatM* hess) {
    const auto ca = jac_.col(a).template head<M>();
    const auto cb = jac_.col(b).template head<M>();
    const double ha = metric_(a) + coupling_, hb = metric_(b) + coupling_;
    if (free_a && free_b) {
      const double det = ha * hb - coupling_ * coupling_;
      hess->noalias() += ((hb / det) * ca + (coupling_ / det) * cb) * ca.transpose();
      hess->noalias() += ((coupling_ / det) * ca + (ha / det) * cb) * cb.transpose();
    } else if (free_a) {
      hess->noalias() += (ca / ha) * ca.transpose();
    } else if (free_b) {
      hess->noalias() += (cb / hb) * cb.transpose();
    }
  };
  VecM c = -r, g;
  MatM a = MatM::Zero();
  // A dead variable (solver.h, never coupled) adds nothing to J x, and x_j(y) = clamp(z0_j)
  // for every y: its part of D(y) is the constant dead_dual.
  double dead_dual = 0.0;
  for (const int j : dead_) {
    const double x = dead_rest_(j);
    z_clamp_(j) = x;
    dead_dual += 0.5 * metric_(j) * (x - z0_(j)) * (x - z0_(j));
  }
  for (const int jj : live_) {
    const Eigen::Index j = jj;
    const auto col = jac_.col(j).template head<M>();
    c.noalias() += z_(j) * col;
    const Eigen::Index p = pair_of(j);
    if (p < 0) {
      a.noalias() += (col / metric_(j)) * col.transpose();
    } else if (p > j) {
      add_pair(j, p, true, true, &a);
    }
  }
  // The start: the last linearisation's multipliers (warm), or those of the problem
  // without bounds.
  const double eps = 1e-12 * std::max(a.trace(), 1e-300);
  VecM y;
  if (warm) {
    y = rest_y_.template head<M>();
  } else {
    // J x_u − J H⁻¹ Jᵀ y = c, x_u = H⁻¹ (m ∘ z0) the rest cost's minimiser (z0 unless a
    // coupled pair's rest weights differ).
    VecM ju = VecM::Zero();
    for (const int jj : live_) {
      const Eigen::Index j = jj;
      const Eigen::Index p = pair_of(j);
      double u = z0_(j);
      if (p >= 0) {
        const PairProblem pair{{metric_(j), metric_(p)}, {z0_(j), z0_(p)},       {0.0, 0.0},
                               {lower_(j), lower_(p)},   {upper_(j), upper_(p)}, coupling_};
        u = pair.Unbounded().x[0];
      }
      ju.noalias() += u * jac_.col(j).template head<M>();
    }
    y = (a + eps * MatM::Identity()).ldlt().solve(ju - c);
  }
  // x(y) into z_clamp_, with D(y), its gradient and the Hessian's negative.
  const auto at = [&](const VecM& yy, VecM* grad, MatM* hess) {
    double dual = dead_dual - yy.dot(c);
    grad->noalias() = -c;
    hess->setZero();
    for (const int jj : live_) {
      const Eigen::Index j = jj;
      const Eigen::Index p = pair_of(j);
      const auto col = jac_.col(j).template head<M>();
      if (p < 0) {
        const double jy = col.dot(yy);
        const double v = z0_(j) - jy / metric_(j);
        const double x = std::clamp(v, lower_(j), upper_(j));
        z_clamp_(j) = x;
        dual += 0.5 * metric_(j) * (x - z0_(j)) * (x - z0_(j)) + jy * x;
        grad->noalias() += x * col;
        if (v > lower_(j) && v < upper_(j)) {
          hess->noalias() += (col / metric_(j)) * col.transpose();
        }
        continue;
      }
      if (p < j) continue;  // with its pair
      const auto colp = jac_.col(p).template head<M>();
      const PairProblem pair{{metric_(j), metric_(p)},    {z0_(j), z0_(p)},
                             {col.dot(yy), colp.dot(yy)}, {lower_(j), lower_(p)},
                             {upper_(j), upper_(p)},      coupling_};
      const PairPoint x = pair.Minimise();
      z_clamp_(j) = x.x[0];
      z_clamp_(p) = x.x[1];
      dual += pair.Value(x.x);
      grad->noalias() += x.x[0] * col + x.x[1] * colp;
      add_pair(j, p, x.free[0], x.free[1], hess);
    }
    return dual;
  };
  const double tolerance = 1e-13 * (1.0 + c.cwiseAbs().maxCoeff());
  double dual = at(y, &g, &a);
  // The generalised Hessian is singular when few variables are free: it is damped by at
  // least eps (1e-12 of the unbounded problem's trace), and 1e4 times more each time the line
  // search finds no ascent (toward the gradient's direction, which has one).
  double damping = eps;
  for (int it = 0; it < 50; ++it) {
    if (g.cwiseAbs().maxCoeff() <= tolerance) {
      step_ = z_clamp_ - z_;
      rest_y_.template head<M>() = y;
      return true;
    }
    const double eps_it = std::max(1e-12 * a.trace(), damping);
    const VecM dy = (a + eps_it * MatM::Identity()).ldlt().solve(g);
    bool moved = false;
    VecM g_trial;
    MatM a_trial;
    for (double t = 1.0; t > 1e-10; t *= 0.5) {
      const VecM y_trial = y + t * dy;
      const double d = at(y_trial, &g_trial, &a_trial);
      if (d >= dual - 1e-14 * std::abs(dual)) {
        y = y_trial;
        dual = d;
        g = g_trial;
        a = a_trial;
        moved = true;
        break;
      }
    }
    if (moved) {
      damping = eps;
    } else if (damping < 1e6 * (eps + a.trace())) {
      damping = 1e4 * eps_it;
    } else {
      break;
    }
  }
  return false;
}

// With coupled pairs (RestPhase): the exact step is set aside for one iteration after an
// exact step that had to be halved this many times; and a stationary exact step is followed
// by the cut step at most this many times per phase.
constexpr int kRestExactCut = 4;
constexpr int kRestPolishes = 3;
constexpr double kRestPolishProgress = 1e-12;  // the least decrease of Q such a cut step makes

template <int M>
void BlendshapeSolver::RestPhase(const Vector5& target, int* iterations) {
  Eigen::Matrix<double, M, 1> r, r_trial;
  Vector5 f;
  double distance = RestDistance2(z_);
  // The first linearisation; the next ones come with each accepted restoration.
  if (!Evaluate<M>(z_, target, &r, &jac_, &f)) return;
  bool warm = false;  // the last accepted step was the dual's: rest_y_ holds its multipliers
  int exact_cut = 0;  // the halvings of the last step, when it was the exact one
  int polishes = 0;   // cut steps accepted after a stationary exact step (coupled)
  for (int it = 0; it < options_.max_iterations; ++it) {
    ++*iterations;
    bool accepted = false;
    bool accepted_exact = false;
    // The exact step of the linearised problem (rest_release), else the primal active set
    // (chained); then, when those do not lower Q, the single cut step; each halved until its
    // restored point lowers Q. When the exact step's linearised point does not lower Q, the
    // phase ends: z_ is a stationary point of the linearisation. With coupled pairs (the
    // smile stages, issue 17) two things more, measured against the add-only walk on the
    // facecap stages. The cut step still has its try there: the exact steps can end where a
    // linearisation lowers Q by less than 1e-15 of 1 + Q, while the add-only walk creeps
    // 100-500 iterations further, down to 4e-8 of 1 + Q lower (12 of 2494 solves); up to
    // three cut steps that lower Q by 1e-12 of 1 + Q (each followed by exact ones again)
    // leave 2 of those above 1e-9 (by 1.14e-9 at most); more is creeping (without the limit:
    // 0 above, but as many iterations as the add-only walk, 2.1x the instructions). And after
    // an exact step cut to 1/16 or less (the linearised minimiser far along a curved fit),
    // the next step is the chained one, which stops at the first bound: without that, exact
    // steps cut to 1/256 crept through the whole max_iterations on one target and ended
    // 1.3e-2 of 1 + Q above the add-only walk, at no stationary point. Neither pays on the
    // uncoupled all-52 solve (Q within 1.02e-10 there without them; 8.5 % more instructions
    // in BM_SolveAll52Regularised's loop with them).
    const bool coupled = coupling_ > 0.0;
    bool solved = false;                // the exact step was solved (it replaces the chained one)
    bool stationary = false;            // and its linearised point does not lower Q
    for (const int kind : {0, 1, 2}) {  // exact, chained, cut
      if (accepted || (stationary && (!coupled || polishes >= kRestPolishes))) break;
      double alpha = 1.0;
      const bool exact = kind == 0;
      if (exact) {
        if (!options_.rest_release || (coupled && exact_cut >= kRestExactCut) ||
            !RestStepDual<M>(r, warm))
          continue;
        solved = true;
      } else if (kind == 1 && solved) {
        continue;
      } else {
        RestStep<M>(r, kind == 1, &alpha);
      }
      // A cut step after a stationary exact one must lower Q by 1e-12 of 1 + Q (not creep).
      const double progress = (stationary ? kRestPolishProgress : kRestProgress) * (1.0 + distance);
      for (int halving = 0; halving < 30 && !accepted; ++halving, alpha *= 0.5) {
        z_trial_ = z_ + alpha * step_;
        Clip(&z_trial_);
        // Q is quadratic, so its value at the linearised point is exact: when not even that
        // point lowers Q measurably, a shorter step will not either. Without this, the last
        // iteration spent 30 halvings (30 restorations) proving it.
        if (RestDistance2(z_trial_) >= distance - progress) {
          stationary = exact && halving == 0;
          break;
        }
        if (!RestoreFit<M>(target, &r_trial, iterations)) continue;
        const double trial_distance = RestDistance2(z_trial_);
        if (trial_distance < distance - progress) {
          z_.swap(z_trial_);
          jac_.swap(jac_trial_);
          r = r_trial;
          distance = trial_distance;
          accepted = true;
          accepted_exact = exact;
          exact_cut = exact ? halving : 0;
          polishes += stationary ? 1 : 0;
        }
      }
    }
    if (!accepted) return;
    warm = accepted_exact;
  }
}

template bool BlendshapeSolver::RestoreFit<3>(const Vector5&, Eigen::Matrix<double, 3, 1>*, int*);
template bool BlendshapeSolver::RestoreFit<5>(const Vector5&, Eigen::Matrix<double, 5, 1>*, int*);
template void BlendshapeSolver::RestStep<3>(const Eigen::Matrix<double, 3, 1>&, bool, double*);
template void BlendshapeSolver::RestStep<5>(const Eigen::Matrix<double, 5, 1>&, bool, double*);
template bool BlendshapeSolver::RestStepDual<3>(const Eigen::Matrix<double, 3, 1>&, bool);
template bool BlendshapeSolver::RestStepDual<5>(const Eigen::Matrix<double, 5, 1>&, bool);
template void BlendshapeSolver::RestPhase<3>(const Vector5&, int*);
template void BlendshapeSolver::RestPhase<5>(const Vector5&, int*);

}  // namespace smiled
