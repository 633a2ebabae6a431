// Exact fast sampler of a PVL level's region: a conservatively classified 2^d-tree cover
// plus rejection sampling from it (DESIGN §4, "exact, fast sampler"). See sampler.h.
#include "smiled/sampler.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

#include "format.h"
#include "sample_result.h"

namespace smiled {

namespace {

using u64 = std::uint64_t;
using u128 = pcg_extras::pcg128_t;

std::string ParamsText(const PvlClassifier& c) {
  const PvlParams& p = c.params();
  return "level " + std::to_string(c.level()) + " with m=" + std::to_string(p.m) +
         ", r=" + FormatRoundTrip(p.r) + (p.r_auto ? " (auto)" : "") +
         ", n=" + std::to_string(p.n) + ", t=" + FormatRoundTrip(p.t);
}

}  // namespace

Status CoverOptions::Validate() const {
  if (!(min_acceptance > 0.0 && min_acceptance <= 0.99)) {
    return Status::InvalidArgument("min_acceptance must be in (0, 0.99]", "min_acceptance");
  }
  if (!(target_acceptance > 0.0 && target_acceptance <= 0.99)) {
    return Status::InvalidArgument("target_acceptance must be in (0, 0.99]", "target_acceptance");
  }
  if (max_depth < 0 || max_depth > 50) {
    return Status::InvalidArgument("max_depth must be in [0, 50]", "max_depth");
  }
  if (min_depth < 0 || min_depth > max_depth) {
    return Status::InvalidArgument("min_depth must be in [0, max_depth]", "min_depth");
  }
  if (max_cells < 1 || max_cells > (std::size_t{1} << 26)) {
    return Status::InvalidArgument("max_cells must be in [1, 2^26]", "max_cells");
  }
  return Status::Ok();
}

Status SampleOptions::Validate() const {
  if (count > 100'000'000) return Status::InvalidArgument("count must be <= 1e8", "count");
  return Status::Ok();
}

std::string_view SampleTerminationName(SampleTermination t) {
  switch (t) {
    case SampleTermination::kCompleted:
      return "completed";
    case SampleTermination::kEmptyRegion:
      return "empty_region";
    case SampleTermination::kAttemptCapReached:
      return "attempt_cap_reached";
  }
  return "completed";
}

// ----------------------------------------------------------------------------------- Cover

struct PvlCover::Impl {
  PvlClassifier classifier;
  CoverStats stats;
  int dim = 0;
  int n = 0;
  double t = 0.0;
  double r = 0.0;
  // Leaf cells in sampling order (in and boundary), then out cells when kept.
  std::vector<double> box;       // per cell: lower[dim], upper[dim]
  std::vector<int> depth;        // per cell
  std::vector<int> boundary;     // per cell: -1 for in, -2 for out, else boundary record index
  std::size_t sample_cells = 0;  // cells [0, sample_cells) take part in sampling
  // Boundary records.
  struct Boundary {
    int w_in = 0;
    int v_in = 0;
    std::uint32_t begin = 0;  // into `list`
    std::uint32_t end = 0;
  };
  std::vector<Boundary> boundaries;
  std::vector<std::uint32_t> list;  // crossing voter indices
  std::vector<double> voters;       // voter points, row-major
  std::vector<char> positive;       // per voter
  // Exact volume-proportional choice: cum_end[i] = sum of integer volumes of cells 0..i.
  std::vector<u128> cum_end;
  std::vector<std::uint32_t> guide;
  u128 total = 0;
  u128 guide_step = 1;  // guide[j] = first cell whose cum_end > j * guide_step

  explicit Impl(PvlClassifier c) : classifier(std::move(c)) {}

  std::size_t Pick(Rng& rng) const {
    const u128 v = UniformIndex128(rng, total);
    std::size_t i = guide[static_cast<std::size_t>(v / guide_step)];
    while (cum_end[i] <= v) ++i;
    return i;
  }

  bool BoundaryPredict(const Boundary& b, const double* x) const {
    int w = b.w_in, v = b.v_in;
    const auto d = static_cast<std::size_t>(dim);
    for (std::uint32_t k = b.begin; k < b.end; ++k) {
      const std::uint32_t j = list[k];
      if (PvlDistance(x, voters.data() + j * d, dim) < r) {
        ++w;
        v += positive[j];
      }
    }
    return PvlDecide(v, w, n, t);
  }

  bool CellPredict(std::size_t i, const double* x) const {
    const int b = boundary[i];
    if (b == -1) return true;
    if (b == -2) return false;
    return BoundaryPredict(boundaries[static_cast<std::size_t>(b)], x);
  }

  bool Propose(Rng& rng, double* x) const {
    const std::size_t i = Pick(rng);
    const auto d = static_cast<std::size_t>(dim);
    const double* lo = box.data() + 2 * d * i;
    const double* hi = lo + d;
    for (std::size_t k = 0; k < d; ++k) {
      x[k] = std::min(lo[k] + (hi[k] - lo[k]) * Uniform01(rng), hi[k]);
    }
    return CellPredict(i, x);
  }
};

namespace {

// A cell of the frontier during the breadth-first build.
struct Frontier {
  std::vector<u64> coords;  // dim per cell
  std::vector<int> w_in, v_in;
  std::vector<std::uint32_t> begin, end;  // into `list`
  std::vector<std::uint32_t> list;
  std::size_t size() const { return w_in.size(); }
  void clear() {
    coords.clear();
    w_in.clear();
    v_in.clear();
    begin.clear();
    end.clear();
    list.clear();
  }
};

enum class Decision { kIn, kOut, kUndecided };

// Can the witnesses/votes of a cell still change the answer? (see sampler.h)
Decision Decide(int w_in, int v_in, int kc, int nc, int n, double t) {
  if (w_in >= n && static_cast<double>(v_in) / static_cast<double>(w_in + nc) >= t) {
    return Decision::kIn;
  }
  if (w_in + kc + nc < n) return Decision::kOut;
  const int b = std::max(0, n - w_in - kc);
  if (static_cast<double>(v_in + kc) / static_cast<double>(w_in + kc + b) < t) {
    return Decision::kOut;
  }
  return Decision::kUndecided;
}

// The out test for crossing voters that come in coincident groups (sampler.h, PvlCellTest).
// Each crossing group g (p_g positives among w_g voters) joins the neighbourhood whole or
// not at all. An upper bound of the vote fraction over every feasible choice: for a total
// W of joining witnesses the votes are at most the fractional-knapsack greedy G(W) (groups
// by p_g / w_g, descending), and a feasible choice has w_in + W >= n, so
//   fraction <= max over W in [0, W_total] of (v_in + G(W)) / max(n, w_in + W).
// G is piecewise linear, so that maximum lies at a prefix end or at w_in + W = n. A small
// relative margin keeps "out" safe against the rounding of PvlDecide's division.
bool CoincidentOut(int w_in, int v_in, std::vector<std::pair<int, int>>& groups, int n, double t) {
  std::sort(groups.begin(), groups.end(), [](const auto& a, const auto& b) {
    return static_cast<long long>(a.first) * b.second > static_cast<long long>(b.first) * a.second;
  });
  const double need = static_cast<double>(n - w_in);  // witnesses still missing for n
  double w = 0.0, v = 0.0, best = 0.0;
  auto at = [&](double ww, double vv) {
    best = std::max(best, (v_in + vv) / std::max(static_cast<double>(n), w_in + ww));
  };
  at(0.0, 0.0);
  for (const auto& [p, size] : groups) {
    if (w < need && w + size > need) at(need, v + (need - w) * p / size);
    w += size;
    v += p;
    at(w, v);
  }
  return best < t * (1.0 - 1e-9);
}

}  // namespace

PvlCellTest::PvlCellTest(const PvlClassifier& classifier)
    : dim_(classifier.dim()),
      n_(classifier.params().n),
      t_(classifier.params().t),
      r_(classifier.params().r) {
  const auto d = static_cast<std::size_t>(dim_);
  const int nv = classifier.num_voters();
  voters_.reserve(static_cast<std::size_t>(nv) * d);
  positive_.reserve(static_cast<std::size_t>(nv));
  for (int j = 0; j < nv; ++j) {
    voters_.insert(voters_.end(), classifier.voter_point(j), classifier.voter_point(j) + dim_);
    positive_.push_back(classifier.voter_is_positive(j) ? 1 : 0);
  }
  const Eigen::VectorXd& dlo = classifier.data().domain_lower();
  const Eigen::VectorXd& dhi = classifier.data().domain_upper();
  // Safety margin of the wholly-in / wholly-out tests: relative to r plus a few ulps of the
  // coordinates' magnitude, so rounding in the sampled point and in PvlDistance can never
  // move a point across a sphere a cell was classified against.
  double scale = 1.0;
  for (std::size_t k = 0; k < d; ++k) {
    scale = std::max({scale, std::abs(dlo(static_cast<Eigen::Index>(k))),
                      std::abs(dhi(static_cast<Eigen::Index>(k)))});
  }
  for (double v : voters_) scale = std::max(scale, std::abs(v));
  const double margin = 1e-9 * r_ + 256.0 * std::numeric_limits<double>::epsilon() * scale;
  r_in_ = r_ - margin;
  r_out_ = r_ + margin;
  // Coincident voters, by their exact coordinates.
  std::vector<std::uint32_t> order(static_cast<std::size_t>(nv));
  for (std::uint32_t j = 0; j < order.size(); ++j) order[j] = j;
  auto point = [&](std::uint32_t j) { return voters_.data() + j * d; };
  std::sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) {
    if (std::lexicographical_compare(point(a), point(a) + d, point(b), point(b) + d)) return true;
    if (std::lexicographical_compare(point(b), point(b) + d, point(a), point(a) + d)) return false;
    return a < b;
  });
  group_.assign(static_cast<std::size_t>(nv), 0);
  for (std::size_t i = 0; i < order.size(); ++i) {
    const bool same =
        i > 0 && std::equal(point(order[i]), point(order[i]) + d, point(order[i - 1]));
    group_[order[i]] = same ? group_[order[i - 1]] : order[i];
    grouped_ = grouped_ || same;
  }
}

CellState PvlCellTest::Classify(const double* lo, const double* hi, const std::uint32_t* begin,
                                const std::uint32_t* end, int* w_in, int* v_in,
                                std::vector<std::uint32_t>* crossing) const {
  const auto d = static_cast<std::size_t>(dim_);
  const std::size_t mark = crossing->size();
  int kc = 0, nc = 0;
  for (const std::uint32_t* it = begin; it != end; ++it) {
    const double* p = voters_.data() + *it * d;
    double dmin2 = 0.0, dmax2 = 0.0;
    for (std::size_t k = 0; k < d; ++k) {
      const double a = lo[k] - p[k], b = p[k] - hi[k];
      const double gap = std::max({a, b, 0.0});
      const double far = std::max(std::abs(a), std::abs(b));
      dmin2 += gap * gap;
      dmax2 += far * far;
    }
    if (std::sqrt(dmax2) < r_in_) {
      ++*w_in;
      *v_in += positive_[*it];
    } else if (!(std::sqrt(dmin2) > r_out_)) {
      crossing->push_back(*it);
      (positive_[*it] ? kc : nc)++;
    }
  }
  switch (Decide(*w_in, *v_in, kc, nc, n_, t_)) {
    case Decision::kIn:
      crossing->resize(mark);
      return CellState::kIn;
    case Decision::kOut:
      crossing->resize(mark);
      return CellState::kOut;
    case Decision::kUndecided:
      break;
  }
  if (grouped_ && kc > 0) {
    // Crossing voters of one point are all crossing (same distances): count them by group.
    std::vector<std::pair<std::uint32_t, std::pair<int, int>>> by_group;  // group, (p, w)
    for (std::size_t k = mark; k < crossing->size(); ++k) {
      const std::uint32_t j = (*crossing)[k];
      by_group.push_back({group_[j], {positive_[j], 1}});
    }
    std::sort(by_group.begin(), by_group.end());
    std::vector<std::pair<int, int>> groups;
    for (std::size_t k = 0; k < by_group.size(); ++k) {
      if (k > 0 && by_group[k].first == by_group[k - 1].first) {
        groups.back().first += by_group[k].second.first;
        groups.back().second += 1;
      } else {
        groups.push_back(by_group[k].second);
      }
    }
    if (CoincidentOut(*w_in, *v_in, groups, n_, t_)) {
      crossing->resize(mark);
      return CellState::kOut;
    }
  }
  return CellState::kBoundary;
}

bool PvlCellTest::Predict(int w_in, int v_in, const std::uint32_t* begin, const std::uint32_t* end,
                          const double* x) const {
  const auto d = static_cast<std::size_t>(dim_);
  int w = w_in, v = v_in;
  for (const std::uint32_t* it = begin; it != end; ++it) {
    if (PvlDistance(x, voters_.data() + *it * d, dim_) < r_) {
      ++w;
      v += positive_[*it];
    }
  }
  return PvlDecide(v, w, n_, t_);
}

Result<PvlCover> PvlCover::Build(const PvlClassifier& classifier, const CoverOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return Unexpected(s);
  const auto t0 = std::chrono::steady_clock::now();
  auto impl = std::make_shared<Impl>(classifier);
  Impl& im = *impl;
  const int dim = classifier.dim();
  const auto d = static_cast<std::size_t>(dim);
  im.dim = dim;
  im.n = classifier.params().n;
  im.t = classifier.params().t;
  im.r = classifier.params().r;
  const int nv = classifier.num_voters();
  im.voters.reserve(static_cast<std::size_t>(nv) * d);
  im.positive.reserve(static_cast<std::size_t>(nv));
  for (int j = 0; j < nv; ++j) {
    im.voters.insert(im.voters.end(), classifier.voter_point(j), classifier.voter_point(j) + dim);
    im.positive.push_back(classifier.voter_is_positive(j) ? 1 : 0);
  }
  const Eigen::VectorXd& dlo = classifier.data().domain_lower();
  const Eigen::VectorXd& dhi = classifier.data().domain_upper();

  const PvlCellTest cell_test(classifier);

  const int max_depth = std::min(options.max_depth, 124 / std::max(dim, 1));  // <= 50
  const std::size_t children = std::size_t{1} << d;
  auto cell_weight = [&](int depth) {
    return u128{1} << (d * static_cast<std::size_t>(max_depth - depth));
  };

  std::vector<double> lo(d), hi(d), probe_x(d);
  auto cell_box = [&](const u64* c, int depth) {
    for (std::size_t k = 0; k < d; ++k) {
      const auto e = static_cast<Eigen::Index>(k);
      const double w = dhi(e) - dlo(e);
      lo[k] = dlo(e) + w * std::ldexp(static_cast<double>(c[k]), -depth);
      hi[k] = c[k] + 1 == (u64{1} << depth)
                  ? dhi(e)
                  : dlo(e) + w * std::ldexp(static_cast<double>(c[k] + 1), -depth);
    }
  };
  auto emit = [&](int depth, int state) {
    im.box.insert(im.box.end(), lo.begin(), lo.end());
    im.box.insert(im.box.end(), hi.begin(), hi.end());
    im.depth.push_back(depth);
    im.boundary.push_back(state);
  };
  std::vector<double> out_box;
  std::vector<int> out_depth;
  u128 in_w = 0;

  // Classifies the cell at (coords, depth) against the parent's crossing list; appends it
  // to `next` when undecided, emits it when in, drops (or records) it when out.
  Frontier cur, next;
  auto classify = [&](const u64* c, int depth, int w_in, int v_in, const std::uint32_t* lb,
                      const std::uint32_t* le) {
    cell_box(c, depth);
    const auto begin = static_cast<std::uint32_t>(next.list.size());
    switch (cell_test.Classify(lo.data(), hi.data(), lb, le, &w_in, &v_in, &next.list)) {
      case CellState::kIn:
        emit(depth, -1);
        in_w += cell_weight(depth);
        return;
      case CellState::kOut:
        if (options.keep_out_cells) {
          out_box.insert(out_box.end(), lo.begin(), lo.end());
          out_box.insert(out_box.end(), hi.begin(), hi.end());
          out_depth.push_back(depth);
        }
        return;
      case CellState::kBoundary:
        next.coords.insert(next.coords.end(), c, c + d);
        next.w_in.push_back(w_in);
        next.v_in.push_back(v_in);
        next.begin.push_back(begin);
        next.end.push_back(static_cast<std::uint32_t>(next.list.size()));
        return;
    }
  };

  {
    std::vector<std::uint32_t> all(static_cast<std::size_t>(nv));
    for (int j = 0; j < nv; ++j) all[static_cast<std::size_t>(j)] = static_cast<std::uint32_t>(j);
    std::vector<u64> root(d, 0);
    classify(root.data(), 0, 0, 0, all.data(), all.data() + all.size());
  }
  // Breadth-first refinement (all frontier cells of a level have the same volume).
  // Before each split, every frontier cell is probed at its 2^d child centres with the
  // exact point test: fhat = the positive fraction, a midpoint-rule estimate of the share of
  // its proposals that would be accepted. Cells probed all-positive (past min_depth) are
  // final boundary leaves; the others are split. Stop when the guaranteed bound or the
  // estimated acceptance reaches its target, or at the depth / cell limits.
  auto finalize = [&](std::size_t i, int at_depth) {
    cell_box(cur.coords.data() + i * d, at_depth);
    Impl::Boundary b;
    b.w_in = cur.w_in[i];
    b.v_in = cur.v_in[i];
    b.begin = static_cast<std::uint32_t>(im.list.size());
    im.list.insert(im.list.end(), cur.list.begin() + cur.begin[i], cur.list.begin() + cur.end[i]);
    b.end = static_cast<std::uint32_t>(im.list.size());
    emit(at_depth, static_cast<int>(im.boundaries.size()));
    im.boundaries.push_back(b);
  };
  auto probe = [&](std::size_t i) {
    Impl::Boundary b{cur.w_in[i], cur.v_in[i], cur.begin[i], cur.end[i]};
    int positive = 0;
    std::vector<double>& x = probe_x;
    for (std::size_t ch = 0; ch < children; ++ch) {
      for (std::size_t k = 0; k < d; ++k) {
        x[k] = lo[k] + (hi[k] - lo[k]) * (((ch >> k) & 1u) ? 0.75 : 0.25);
      }
      int w = b.w_in, v = b.v_in;
      for (std::uint32_t e = b.begin; e < b.end; ++e) {
        const std::uint32_t j = cur.list[e];
        if (PvlDistance(x.data(), im.voters.data() + j * d, dim) < im.r) {
          ++w;
          v += im.positive[j];
        }
      }
      positive += PvlDecide(v, w, im.n, im.t) ? 1 : 0;
    }
    return positive;
  };
  int depth = 0;
  std::vector<u64> child(d);
  std::vector<int> probes;
  u128 final_w = 0;        // volume of the boundary leaves finalized so far
  double final_hit = 0.0;  // their estimated accepted volume
  double estimate = 0.0;
  while (true) {
    std::swap(cur, next);
    next.clear();
    if (cur.size() == 0) break;
    const u128 w = cell_weight(depth);
    probes.assign(cur.size(), 0);
    double hit = final_hit;
    for (std::size_t i = 0; i < cur.size(); ++i) {
      cell_box(cur.coords.data() + i * d, depth);
      probes[i] = probe(i);
      hit += static_cast<double>(w) * probes[i] / static_cast<double>(children);
    }
    const double total_w = static_cast<double>(in_w) + static_cast<double>(final_w) +
                           static_cast<double>(cur.size()) * static_cast<double>(w);
    const double bound = static_cast<double>(in_w) / total_w;
    estimate = (static_cast<double>(in_w) + hit) / total_w;
    std::size_t splits = 0;
    for (std::size_t i = 0; i < cur.size(); ++i) {
      splits += (depth < options.min_depth || probes[i] < static_cast<int>(children)) ? 1 : 0;
    }
    const std::size_t leaves = im.boundary.size() + (cur.size() - splits);
    if ((depth >= options.min_depth &&
         (bound >= options.min_acceptance || estimate >= options.target_acceptance)) ||
        depth >= max_depth || leaves + splits * children > options.max_cells) {
      break;
    }
    for (std::size_t i = 0; i < cur.size(); ++i) {
      if (depth >= options.min_depth && probes[i] == static_cast<int>(children)) {
        finalize(i, depth);
        final_w += w;
        final_hit += static_cast<double>(w);
        continue;
      }
      const u64* c = cur.coords.data() + i * d;
      for (std::size_t ch = 0; ch < children; ++ch) {
        for (std::size_t k = 0; k < d; ++k) child[k] = 2 * c[k] + ((ch >> k) & 1u);
        classify(child.data(), depth + 1, cur.w_in[i], cur.v_in[i], cur.list.data() + cur.begin[i],
                 cur.list.data() + cur.end[i]);
      }
    }
    ++depth;
  }
  // The remaining frontier (in `cur`) becomes boundary leaves too.
  for (std::size_t i = 0; i < cur.size(); ++i) finalize(i, depth);
  if (cur.size() == 0 && in_w + final_w > 0) {
    estimate = (static_cast<double>(in_w) + final_hit) / static_cast<double>(in_w + final_w);
  }
  im.sample_cells = im.boundary.size();
  // Volume-proportional choice with integer volumes (exact), guide table for O(1) lookup.
  im.cum_end.reserve(im.sample_cells);
  for (std::size_t i = 0; i < im.sample_cells; ++i) {
    im.total += cell_weight(im.depth[i]);
    im.cum_end.push_back(im.total);
  }
  if (im.sample_cells > 0) {
    const std::size_t g = im.sample_cells;
    im.guide_step = (im.total + g - 1) / g;  // ceil: v / step < g for every v < total
    im.guide.resize(g);
    std::size_t i = 0;
    for (std::size_t j = 0; j < g; ++j) {
      const u128 start = static_cast<u128>(j) * im.guide_step;
      while (i + 1 < g && im.cum_end[i] <= start) ++i;
      im.guide[j] = static_cast<std::uint32_t>(i);
    }
  }
  for (std::size_t i = 0; i < out_depth.size(); ++i) {
    im.box.insert(im.box.end(), out_box.begin() + static_cast<std::ptrdiff_t>(2 * d * i),
                  out_box.begin() + static_cast<std::ptrdiff_t>(2 * d * (i + 1)));
    im.depth.push_back(out_depth[i]);
    im.boundary.push_back(-2);
  }

  CoverStats& st = im.stats;
  st.boundary_cells = im.boundaries.size();
  st.in_cells = im.sample_cells - st.boundary_cells;
  st.crossing_entries = im.list.size();
  const double domain_w = std::ldexp(1.0, static_cast<int>(d) * max_depth);
  const u128 bnd_total = im.total - in_w;
  st.in_volume_fraction = static_cast<double>(in_w) / domain_w;
  st.boundary_volume_fraction = static_cast<double>(bnd_total) / domain_w;
  st.acceptance_lower_bound =
      im.total == 0 ? 0.0 : static_cast<double>(in_w) / static_cast<double>(im.total);
  st.acceptance_estimate = st.empty ? 0.0 : std::max(estimate, st.acceptance_lower_bound);
  st.depth = depth;
  st.empty = im.sample_cells == 0;
  st.target_met = !st.empty && (st.acceptance_lower_bound >= options.min_acceptance ||
                                st.acceptance_estimate >= options.target_acceptance);
  st.build_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return PvlCover(std::move(impl));
}

const PvlClassifier& PvlCover::classifier() const { return impl_->classifier; }
const CoverStats& PvlCover::stats() const { return impl_->stats; }
std::size_t PvlCover::num_cells() const { return impl_->boundary.size(); }

CoverCell PvlCover::cell(std::size_t i) const {
  const Impl& im = *impl_;
  const auto d = static_cast<std::size_t>(im.dim);
  CoverCell c;
  c.lower.resize(im.dim);
  c.upper.resize(im.dim);
  for (std::size_t k = 0; k < d; ++k) {
    c.lower(static_cast<Eigen::Index>(k)) = im.box[2 * d * i + k];
    c.upper(static_cast<Eigen::Index>(k)) = im.box[2 * d * i + d + k];
  }
  const int b = im.boundary[i];
  c.state = b == -1 ? CellState::kIn : b == -2 ? CellState::kOut : CellState::kBoundary;
  c.depth = im.depth[i];
  return c;
}

bool PvlCover::CellPredict(std::size_t i, const double* scaled) const {
  return impl_->CellPredict(i, scaled);
}

bool PvlCover::ProposeOne(Rng& rng, double* out) const { return impl_->Propose(rng, out); }

// -------------------------------------------------------------------------------- Sampling

namespace {

SampleResult Finish(const PvlClassifier& c, std::vector<double>& pts, std::size_t proposals,
                    SampleTermination termination, std::string message) {
  return internal::FinishSample(pts, c.dim(), &c.data().scaling(), proposals, termination,
                                std::move(message));
}

std::string CapMessage(const PvlClassifier& c, std::size_t cap, std::size_t got, std::size_t want) {
  return "attempt cap of " + std::to_string(cap) + " proposals reached with " +
         std::to_string(got) + " of " + std::to_string(want) + " points: the positive region of " +
         ParamsText(c) + " is empty or very small";
}

}  // namespace

Result<SampleResult> SampleExact(const PvlCover& cover, const SampleOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return Unexpected(s);
  const PvlClassifier& c = cover.classifier();
  std::vector<double> pts;
  if (cover.stats().empty) {
    return Finish(
        c, pts, 0,
        options.count == 0 ? SampleTermination::kCompleted : SampleTermination::kEmptyRegion,
        options.count == 0 ? std::string()
                           : "empty positive region: PVL is false everywhere in the "
                             "domain for " +
                                 ParamsText(c));
  }
  const std::size_t cap =
      options.max_attempts != 0 ? options.max_attempts : 1'000'000 + 1000 * options.count;
  const auto d = static_cast<std::size_t>(c.dim());
  pts.resize(options.count * d);
  Rng rng = MakeRng(options.seed, options.stream);
  std::size_t got = 0, proposals = 0;
  while (got < options.count && proposals < cap) {
    ++proposals;
    if (cover.ProposeOne(rng, pts.data() + got * d)) ++got;
  }
  pts.resize(got * d);
  if (got < options.count) {
    return Finish(c, pts, proposals, SampleTermination::kAttemptCapReached,
                  CapMessage(c, cap, got, options.count));
  }
  return Finish(c, pts, proposals, SampleTermination::kCompleted, {});
}

Result<SampleResult> SampleNaive(const PvlClassifier& classifier, const SampleOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return Unexpected(s);
  const std::size_t cap =
      options.max_attempts != 0 ? options.max_attempts : 1'000'000 + 10'000 * options.count;
  const int dim = classifier.dim();
  const auto d = static_cast<std::size_t>(dim);
  const Eigen::VectorXd& lo = classifier.data().domain_lower();
  const Eigen::VectorXd& hi = classifier.data().domain_upper();
  std::vector<double> pts(options.count * d);
  Rng rng = MakeRng(options.seed, options.stream);
  std::size_t got = 0, proposals = 0;
  while (got < options.count && proposals < cap) {
    ++proposals;
    double* x = pts.data() + got * d;
    for (int k = 0; k < dim; ++k) x[k] = std::min(lo(k) + (hi(k) - lo(k)) * Uniform01(rng), hi(k));
    if (classifier.Predict(x)) ++got;
  }
  pts.resize(got * d);
  if (got < options.count) {
    return Finish(classifier, pts, proposals, SampleTermination::kAttemptCapReached,
                  CapMessage(classifier, cap, got, options.count));
  }
  return Finish(classifier, pts, proposals, SampleTermination::kCompleted, {});
}

}  // namespace smiled
