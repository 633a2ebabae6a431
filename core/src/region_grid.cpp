// PosteriorSdGrid (smiled/region.h, "σ at a point, from a grid"): certified bounds of the
// computed posterior sd at a point from the posterior covariance at nearby grid nodes.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "region_internal.h"
#include "smiled/region.h"

namespace smiled {

namespace {

constexpr double kEps = std::numeric_limits<double>::epsilon();
constexpr int kWidth = 4;                 // stencil nodes per axis: i − 1 .. i + 2
constexpr int kMaxDim = 3;                // 4³ = 64 stencil nodes
constexpr int kOffsets = 2 * kWidth - 1;  // node offsets −3 .. 3 per axis
constexpr int kMaxStencil = 64;

int Power(int base, int exp) {
  int p = 1;
  for (int i = 0; i < exp; ++i) p *= base;
  return p;
}

}  // namespace

struct PosteriorSdGrid::Impl {
  std::shared_ptr<const PerceptionModel> model;
  int dim = 0;
  int stencil = 0;  // M = 4^dim
  double signal_var = 1.0;
  double spacing = 0.0;
  double build_seconds = 0.0;
  double var_margin = 0.0;            // of a computed σ² (and of a table entry)
  std::array<int, kMaxDim> cells{};   // N_k cells per axis
  std::array<int, kMaxDim> count{};   // N_k + 3 nodes per axis
  std::array<int, kMaxDim> stride{};  // linear node index = Σ a_k stride_k
  std::array<double, kMaxDim> lower{}, upper{}, step{}, inv_length{};
  // Node coordinates per axis in ARD units: axis[k][a] = (lower_k + (a − 1) h_k) / ℓ_k.
  std::array<std::vector<double>, kMaxDim> axis;
  std::size_t nodes = 0;
  int offsets = 0;  // 7^dim
  // table[node · offsets + o] = G(node, node + offset o); NaN where node + o is off the grid.
  std::vector<double> table;
  // The stencil: K_SS⁻¹ (M × M, row-major), K_SS, each node's offset from the cell's
  // first stencil node (linear, in nodes) and the table offset index of each pair.
  std::vector<double> kinv, kss;
  std::vector<int> node_offset;                       // M
  std::vector<int> pair_offset;                       // M × M
  std::vector<std::array<int, kMaxDim>> stencil_pos;  // M: w_k in 0..3

  // The offset index of a node difference δ (each in −3..3).
  int OffsetIndex(const int* delta) const {
    int o = 0;
    for (int k = 0; k < dim; ++k) o = o * kOffsets + (delta[k] + kWidth - 1);
    return o;
  }
  double Kernel(double r2) const { return model->KernelOfDistance(std::sqrt(r2)); }
};

Status SdGridOptions::Validate() const {
  if (!(spacing > 0.0 && spacing <= 10.0)) {
    return Status::InvalidArgument("spacing must be in (0, 10]", "spacing");
  }
  if (max_nodes < 64 || max_nodes > (std::size_t{1} << 22)) {
    return Status::InvalidArgument("max_nodes must be in [64, 4194304]", "max_nodes");
  }
  return Status::Ok();
}

PosteriorSdGrid::PosteriorSdGrid(std::unique_ptr<const Impl> impl) : impl_(std::move(impl)) {}

const PerceptionModel& PosteriorSdGrid::model() const { return *impl_->model; }
const std::shared_ptr<const PerceptionModel>& PosteriorSdGrid::model_ptr() const {
  return impl_->model;
}
std::size_t PosteriorSdGrid::nodes() const { return impl_->nodes; }
double PosteriorSdGrid::spacing() const { return impl_->spacing; }
double PosteriorSdGrid::build_seconds() const { return impl_->build_seconds; }
std::size_t PosteriorSdGrid::bytes() const {
  return impl_->table.capacity() * sizeof(double) +
         (impl_->kinv.capacity() + impl_->kss.capacity()) * sizeof(double) +
         impl_->pair_offset.capacity() * sizeof(int);
}

namespace {

// The grid's geometry: N_k cells per axis with steps h_k ≤ s ℓ_k, s the least step ≥ the
// asked one whose grid has at most max_nodes nodes (s grows by 5 % until it fits).
void Layout(PosteriorSdGrid::Impl& g, const Eigen::VectorXd& lo, const Eigen::VectorXd& hi,
            const GpHyperparameters& th, const SdGridOptions& o) {
  double s = o.spacing;
  while (true) {
    std::size_t total = 1;
    double used = 0.0;
    for (int k = 0; k < g.dim; ++k) {
      const double extent = hi(k) - lo(k);
      const double target = s * th.length_scales(k);
      const double cells = std::max(1.0, std::ceil(extent / target));
      g.cells[static_cast<std::size_t>(k)] = static_cast<int>(std::min(cells, 1e6));
      // A (nearly) flat axis keeps the target step: the stencil then reaches past the
      // domain, which only loosens the bound (any nodes give a valid one), where steps far
      // below ℓ would make K_SS singular.
      g.step[static_cast<std::size_t>(k)] =
          extent > 0.05 * target ? extent / g.cells[static_cast<std::size_t>(k)] : target;
      used = std::max(used, g.step[static_cast<std::size_t>(k)] / th.length_scales(k));
      total *= static_cast<std::size_t>(g.cells[static_cast<std::size_t>(k)] + kWidth - 1);
    }
    if (total <= o.max_nodes) {
      g.nodes = total;
      g.spacing = used;
      return;
    }
    s *= 1.05;
  }
}

// K_SS of the stencil from the steps, its inverse, and the index tables.
Status StencilTables(PosteriorSdGrid::Impl& g) {
  const int m = g.stencil;
  g.stencil_pos.resize(static_cast<std::size_t>(m));
  g.node_offset.resize(static_cast<std::size_t>(m));
  for (int j = 0; j < m; ++j) {
    int rest = j, lin = 0;
    for (int k = g.dim - 1; k >= 0; --k) {
      const auto ku = static_cast<std::size_t>(k);
      g.stencil_pos[static_cast<std::size_t>(j)][ku] = rest % kWidth;
      lin += (rest % kWidth) * g.stride[ku];
      rest /= kWidth;
    }
    g.node_offset[static_cast<std::size_t>(j)] = lin;
  }
  Eigen::MatrixXd kss(m, m);
  g.pair_offset.resize(static_cast<std::size_t>(m * m));
  for (int j = 0; j < m; ++j) {
    for (int l = 0; l < m; ++l) {
      int delta[kMaxDim] = {0, 0, 0};
      double r2 = 0.0;
      for (int k = 0; k < g.dim; ++k) {
        const auto ku = static_cast<std::size_t>(k);
        delta[k] = g.stencil_pos[static_cast<std::size_t>(l)][ku] -
                   g.stencil_pos[static_cast<std::size_t>(j)][ku];
        const double t = delta[k] * g.step[ku] * g.inv_length[ku];
        r2 += t * t;
      }
      kss(j, l) = g.Kernel(r2);
      g.pair_offset[static_cast<std::size_t>(j * m + l)] = g.OffsetIndex(delta);
    }
  }
  Eigen::LLT<Eigen::MatrixXd> llt(kss);
  if (llt.info() != Eigen::Success) {
    return Status::FailedPrecondition("the grid stencil's kernel matrix does not factor");
  }
  const Eigen::MatrixXd inv = llt.solve(Eigen::MatrixXd::Identity(m, m));
  g.kinv.resize(static_cast<std::size_t>(m * m));
  g.kss.resize(static_cast<std::size_t>(m * m));
  for (int j = 0; j < m; ++j) {
    for (int l = 0; l < m; ++l) {
      g.kinv[static_cast<std::size_t>(j * m + l)] = inv(j, l);
      g.kss[static_cast<std::size_t>(j * m + l)] = kss(j, l);
    }
  }
  return Status::Ok();
}

// The node coordinates of linear index `node` into z (ARD-scaled, divided by ℓ).
void NodeArd(const PosteriorSdGrid::Impl& g, std::size_t node, double* z) {
  for (int k = 0; k < g.dim; ++k) {
    const auto ku = static_cast<std::size_t>(k);
    const std::size_t a =
        (node / static_cast<std::size_t>(g.stride[ku])) % static_cast<std::size_t>(g.count[ku]);
    z[k] = g.axis[ku][a];
  }
}

// The table, slab by slab of the first axis: V_a = L⁻¹ K(X, slab a) (one matrix solve per
// slab), kept for the last four slabs, and every pair of nodes at most 3 steps apart per
// axis. False when cancelled.
bool FillTable(PosteriorSdGrid::Impl& g, const std::function<bool()>& cancelled) {
  const PerceptionModel& m = *g.model;
  const Eigen::MatrixXd& x = m.data().x;
  const Eigen::Index n = m.size();
  const int slabs = g.count[0];
  const auto per_slab = static_cast<Eigen::Index>(g.nodes / static_cast<std::size_t>(slabs));
  g.offsets = Power(kOffsets, g.dim);
  g.table.assign(g.nodes * static_cast<std::size_t>(g.offsets),
                 std::numeric_limits<double>::quiet_NaN());
  Eigen::MatrixXd faces(n, g.dim);  // ARD-scaled
  for (int k = 0; k < g.dim; ++k)
    faces.col(k) = x.col(k) * g.inv_length[static_cast<std::size_t>(k)];
  std::array<Eigen::MatrixXd, kWidth> v;
  std::vector<double> zj(static_cast<std::size_t>(g.dim)), zl(static_cast<std::size_t>(g.dim));
  for (int a = 0; a < slabs; ++a) {
    if (cancelled && cancelled()) return false;
    Eigen::MatrixXd& va = v[static_cast<std::size_t>(a % kWidth)];
    va.resize(n, per_slab);
    const std::size_t first = static_cast<std::size_t>(a) * static_cast<std::size_t>(per_slab);
    for (Eigen::Index j = 0; j < per_slab; ++j) {
      NodeArd(g, first + static_cast<std::size_t>(j), zj.data());
      for (Eigen::Index i = 0; i < n; ++i) {
        double r2 = 0.0;
        for (int k = 0; k < g.dim; ++k) {
          const double t = faces(i, k) - zj[static_cast<std::size_t>(k)];
          r2 += t * t;
        }
        va(i, j) = g.Kernel(r2);
      }
    }
    m.cholesky_lower().triangularView<Eigen::Lower>().solveInPlace(va);
    // Pairs (j in slab a, l in slab a − Δ0), Δ0 = 0..3, other offsets −3..3.
    for (Eigen::Index j = 0; j < per_slab; ++j) {
      const std::size_t nj = first + static_cast<std::size_t>(j);
      NodeArd(g, nj, zj.data());
      for (int o = 0; o < g.offsets; ++o) {
        int delta[kMaxDim] = {0, 0, 0};
        int rest = o;
        for (int k = g.dim - 1; k >= 0; --k) {
          delta[k] = rest % kOffsets - (kWidth - 1);
          rest /= kOffsets;
        }
        if (delta[0] > 0 || a + delta[0] < 0) continue;  // the later slab fills those
        long long nl = static_cast<long long>(nj);
        bool inside = true;
        for (int k = 0; k < g.dim; ++k) {
          const auto ku = static_cast<std::size_t>(k);
          const long long ak =
              static_cast<long long>((nj / static_cast<std::size_t>(g.stride[ku])) %
                                     static_cast<std::size_t>(g.count[ku]));
          if (ak + delta[k] < 0 || ak + delta[k] >= g.count[ku]) inside = false;
          nl += static_cast<long long>(delta[k]) * g.stride[ku];
        }
        if (!inside) continue;
        const auto nlu = static_cast<std::size_t>(nl);
        NodeArd(g, nlu, zl.data());
        double r2 = 0.0;
        for (int k = 0; k < g.dim; ++k) {
          const double t = zj[static_cast<std::size_t>(k)] - zl[static_cast<std::size_t>(k)];
          r2 += t * t;
        }
        const Eigen::MatrixXd& vl = v[static_cast<std::size_t>((a + delta[0]) % kWidth)];
        const auto jl = static_cast<Eigen::Index>(nlu - static_cast<std::size_t>(a + delta[0]) *
                                                            static_cast<std::size_t>(per_slab));
        const double cov = g.Kernel(r2) - va.col(j).dot(vl.col(jl));
        int neg[kMaxDim] = {0, 0, 0};
        for (int k = 0; k < g.dim; ++k) neg[k] = -delta[k];
        g.table[nj * static_cast<std::size_t>(g.offsets) + static_cast<std::size_t>(o)] = cov;
        g.table[nlu * static_cast<std::size_t>(g.offsets) +
                static_cast<std::size_t>(g.OffsetIndex(neg))] = cov;
      }
    }
  }
  return true;
}

}  // namespace

Result<std::shared_ptr<const PosteriorSdGrid>> PosteriorSdGrid::Build(
    std::shared_ptr<const PerceptionModel> model, const Eigen::VectorXd& lower,
    const Eigen::VectorXd& upper, const SdGridOptions& options,
    const std::function<bool()>& cancelled) {
  if (!model) return Unexpected(Status::InvalidArgument("a perception model is required", "model"));
  if (Status s = options.Validate(); !s.ok()) return Unexpected(s);
  const int d = model->dim();
  if (d > kMaxDim) {
    return Unexpected(Status::InvalidArgument("the sd grid supports at most 3 features", "dim"));
  }
  if (lower.size() != d || upper.size() != d || !lower.allFinite() || !upper.allFinite() ||
      (lower.array() > upper.array()).any()) {
    return Unexpected(
        Status::InvalidArgument("the domain must be finite, of the model's dimension, lower <= "
                                "upper",
                                "domain"));
  }
  const auto t0 = std::chrono::steady_clock::now();
  auto g = std::make_unique<Impl>();
  g->model = std::move(model);
  g->dim = d;
  g->stencil = Power(kWidth, d);
  const GpHyperparameters& th = g->model->hyperparameters();
  g->signal_var = g->model->KernelOfDistance(0.0);
  for (int k = 0; k < d; ++k) {
    const auto ku = static_cast<std::size_t>(k);
    g->lower[ku] = lower(k);
    g->upper[ku] = upper(k);
    g->inv_length[ku] = 1.0 / th.length_scales(k);
  }
  Layout(*g, lower, upper, th, options);
  std::size_t stride = 1;
  for (int k = d - 1; k >= 0; --k) {
    const auto ku = static_cast<std::size_t>(k);
    g->count[ku] = g->cells[ku] + kWidth - 1;
    g->stride[ku] = static_cast<int>(stride);
    stride *= static_cast<std::size_t>(g->count[ku]);
    g->axis[ku].resize(static_cast<std::size_t>(g->count[ku]));
    for (int a = 0; a < g->count[ku]; ++a) {
      g->axis[ku][static_cast<std::size_t>(a)] =
          (g->lower[ku] + (a - 1) * g->step[ku]) * g->inv_length[ku];
    }
  }
  if (Status s = StencilTables(*g); !s.ok()) return Unexpected(s);
  if (!FillTable(*g, cancelled)) {
    return Unexpected(Status::Unavailable("cancelled: the sd grid was not finished"));
  }
  g->var_margin = region_internal::VarMargin(static_cast<double>(g->model->size()), g->signal_var,
                                             region_internal::DiagonalNoise(*g->model));
  g->build_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return std::shared_ptr<const PosteriorSdGrid>(new PosteriorSdGrid(std::move(g)));
}

Interval PosteriorSdGrid::Sd(const double* scaled) const {
  const Impl& g = *impl_;
  const double prior_hi = std::sqrt(g.signal_var) * (1.0 + 1e-12);
  const Interval prior{0.0, prior_hi};
  // The cell, and the first stencil node (cell index − 1 + 1 in node indices: the same).
  std::size_t base = 0;
  double xa[kMaxDim] = {0, 0, 0};
  int cell[kMaxDim] = {0, 0, 0};
  for (int k = 0; k < g.dim; ++k) {
    const auto ku = static_cast<std::size_t>(k);
    const double v = scaled[k];
    if (!(v >= g.lower[ku] && v <= g.upper[ku])) return prior;  // NaN too
    const double t = g.step[ku] > 0.0 ? (v - g.lower[ku]) / g.step[ku] : 0.0;
    cell[k] = std::clamp(static_cast<int>(t), 0, g.cells[ku] - 1);
    base += static_cast<std::size_t>(cell[k]) * static_cast<std::size_t>(g.stride[ku]);
    xa[k] = v * g.inv_length[ku];
  }
  const int m = g.stencil;
  std::array<double, kMaxStencil> kx{}, c{};
  for (int j = 0; j < m; ++j) {
    double r2 = 0.0;
    for (int k = 0; k < g.dim; ++k) {
      const auto ku = static_cast<std::size_t>(k);
      const int a = cell[k] + g.stencil_pos[static_cast<std::size_t>(j)][ku];
      const double t = xa[k] - g.axis[ku][static_cast<std::size_t>(a)];
      r2 += t * t;
    }
    kx[static_cast<std::size_t>(j)] = g.Kernel(r2);
  }
  // c = K_SS⁻¹ k_S(x); any c gives a valid bound, this one a tight one. Then
  // ‖R_c‖² = σ_f² − 2 cᵀk + cᵀK_SS c, and q = cᵀGc from the table.
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  std::array<double, kMaxStencil> kc{};
  const Eigen::Map<const Eigen::VectorXd> kv(kx.data(), m);
  Eigen::Map<Eigen::VectorXd> cv(c.data(), m), kcv(kc.data(), m);
  cv.noalias() = Eigen::Map<const RowMajor>(g.kinv.data(), m, m) * kv;
  kcv.noalias() = Eigen::Map<const RowMajor>(g.kss.data(), m, m) * cv;
  const double c1 = cv.lpNorm<1>(), ck = cv.dot(kv), ckc = cv.dot(kcv);
  double q = 0.0;
  const double* table = g.table.data() + base * static_cast<std::size_t>(g.offsets);
  for (int j = 0; j < m; ++j) {
    const int* prow = g.pair_offset.data() + static_cast<std::size_t>(j * m);
    const double* trow =
        table + static_cast<std::size_t>(g.node_offset[static_cast<std::size_t>(j)]) *
                    static_cast<std::size_t>(g.offsets);
    double sg = 0.0;
    for (int l = 0; l < m; ++l) sg += trow[prow[l]] * c[static_cast<std::size_t>(l)];
    q += c[static_cast<std::size_t>(j)] * sg;
  }
  const double mm = static_cast<double>(m);
  const double e2_margin = (4.0 * mm + 256.0) * kEps * g.signal_var * (1.0 + c1) * (1.0 + c1);
  const double e2 = g.signal_var - 2.0 * ck + ckc;
  const double reach = std::sqrt(std::max(e2, 0.0) + e2_margin);
  const double q_margin = c1 * c1 * (2.0 * g.var_margin + 4.0 * (mm + 2.0) * kEps * g.signal_var);
  if (!std::isfinite(q) || !std::isfinite(reach)) return prior;
  // The exact σ, then the computed one (within var_margin in σ²).
  const double lo_exact = std::max(0.0, std::sqrt(std::max(0.0, q - q_margin)) - reach);
  const double hi_exact = std::sqrt(std::max(0.0, q + q_margin)) + reach;
  Interval out;
  out.lo = std::sqrt(std::max(0.0, lo_exact * lo_exact - g.var_margin)) * (1.0 - 1e-12);
  out.hi = std::min(std::sqrt(hi_exact * hi_exact + g.var_margin) * (1.0 + 1e-12), prior_hi);
  if (!(out.lo <= out.hi)) return prior;
  return out;
}

}  // namespace smiled
