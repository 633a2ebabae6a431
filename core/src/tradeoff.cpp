// Precision–variety trade-off (the report's §6.2; DESIGN §4). See tradeoff.h.
#include "smiled/tradeoff.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <optional>
#include <vector>

#include "kdtree.h"

namespace smiled {

Status TradeoffOptions::Validate() const {
  if (m_min < 1) return Status::InvalidArgument("m_min must be >= 1", "m_min");
  if (m_max < m_min || m_max - m_min > 999) {
    return Status::InvalidArgument("m_max must be in [m_min, m_min + 999]", "m_max");
  }
  PvlOptions p = pvl;
  p.m = m_min;
  if (Status s = p.Validate(); !s.ok()) return s;
  if (!(precision_floor >= 0.0 && precision_floor <= 1.0)) {
    return Status::InvalidArgument("precision_floor must be in [0, 1]", "precision_floor");
  }
  if (samples_per_fold < 2 || samples_per_fold > 100000) {
    return Status::InvalidArgument("samples_per_fold must be in [2, 100000]", "samples_per_fold");
  }
  return cover.Validate();
}

namespace {

// Hold-one-out predictions of every face for every m without training a classifier per fold
// (exact: the same counts Algorithm 1 makes on data.WithoutFace(f)).
//   * Fold f keeps the other faces' labels, so its negatives are neg \ {f}, its positives
//     pos \ {f}. A positive's margin in fold f is its distance to the nearest negative
//     other than f: the full-data margin, unless f is that nearest negative (then the
//     second-nearest distance; equal when the two tie).
//   * Held-out face f is predicted with the voters within r of it: negatives (a count that
//     does not depend on m) and kept positives, i.e. positive neighbours whose rank in the
//     fold's margin order is < m. So per fold, the sorted ranks of its positive neighbours
//     give votes(m) for every m by one pass; witnesses(m) = negatives + votes(m).
struct HoldOut {
  std::vector<int> negative_witnesses;         // per face
  std::vector<std::vector<int>> rank_of_vote;  // per face: ranks (fold order), ascending
  std::vector<int> full_rank;                  // per face: rank in the full data (-1: negative)
  std::vector<int> full_order;                 // positives (faces) in full-data margin order
  // Per positive face: margin, the distance to the second-nearest negative, and the face of
  // the nearest negative (-1 without negatives).
  std::vector<double> margin, second;
  std::vector<int> nearest;
  std::vector<std::vector<int>> moved;  // per negative face f: positives whose nearest is f
};

// Margin order of PvlClassifier::Train: descending, ties by id.
bool Precedes(const PvlData& data, const std::vector<double>& margin, int a, int b) {
  const double ma = margin[static_cast<std::size_t>(a)], mb = margin[static_cast<std::size_t>(b)];
  if (ma != mb) return ma > mb;
  return data.id(a) < data.id(b);
}

// The positives of fold f (faces) in that fold's margin order.
std::vector<int> FoldOrder(const PvlData& data, const HoldOut& h, int f) {
  std::vector<int> order;
  order.reserve(h.full_order.size());
  for (int i : h.full_order)
    if (i != f) order.push_back(i);
  const std::vector<int>& changed = h.moved[static_cast<std::size_t>(f)];
  if (changed.empty()) return order;
  std::vector<double> margin = h.margin;
  for (int j : changed) margin[static_cast<std::size_t>(j)] = h.second[static_cast<std::size_t>(j)];
  std::sort(order.begin(), order.end(), [&](int a, int b) { return Precedes(data, margin, a, b); });
  return order;
}

HoldOut ComputeHoldOut(const PvlData& data, int level, double r) {
  const int rows = data.size();
  const auto n = static_cast<std::size_t>(rows);
  const int d = data.dim();
  std::vector<int> neg;
  HoldOut h;
  for (int i = 0; i < rows; ++i) (data.label(i) == level ? h.full_order : neg).push_back(i);
  std::vector<double> neg_pts;
  neg_pts.reserve(neg.size() * static_cast<std::size_t>(d));
  for (int i : neg) neg_pts.insert(neg_pts.end(), data.scaled_point(i), data.scaled_point(i) + d);
  const internal::PointIndex neg_index(std::move(neg_pts), d);
  const double inf = std::numeric_limits<double>::infinity();
  h.margin.assign(n, inf);
  h.second.assign(n, inf);
  h.nearest.assign(n, -1);
  h.moved.resize(n);
  if (!neg.empty()) {
    for (int i : h.full_order) {
      const auto iu = static_cast<std::size_t>(i);
      const auto nn = neg_index.Nearest(data.scaled_point(i), 2);
      h.margin[iu] = nn[0].second;
      h.nearest[iu] = neg[nn[0].first];
      if (nn.size() > 1) h.second[iu] = nn[1].second;
      h.moved[static_cast<std::size_t>(h.nearest[iu])].push_back(i);
    }
  }
  std::sort(h.full_order.begin(), h.full_order.end(),
            [&](int a, int b) { return Precedes(data, h.margin, a, b); });
  h.full_rank.assign(n, -1);
  for (std::size_t k = 0; k < h.full_order.size(); ++k) {
    h.full_rank[static_cast<std::size_t>(h.full_order[k])] = static_cast<int>(k);
  }
  std::vector<double> all_pts;
  all_pts.reserve(n * static_cast<std::size_t>(d));
  for (int i = 0; i < rows; ++i) {
    all_pts.insert(all_pts.end(), data.scaled_point(i), data.scaled_point(i) + d);
  }
  const internal::PointIndex all_index(std::move(all_pts), d);
  h.negative_witnesses.assign(n, 0);
  h.rank_of_vote.resize(n);
  std::vector<int> fold_rank(n, -1);
  for (int f = 0; f < rows; ++f) {
    const auto fu = static_cast<std::size_t>(f);
    const bool f_positive = data.label(f) == level;
    const bool reordered = !h.moved[fu].empty();
    if (reordered) {
      const std::vector<int> order = FoldOrder(data, h, f);
      for (std::size_t k = 0; k < order.size(); ++k) {
        fold_rank[static_cast<std::size_t>(order[k])] = static_cast<int>(k);
      }
    }
    std::vector<int>& ranks = h.rank_of_vote[fu];
    all_index.ForEachWithin(data.scaled_point(f), r, [&](std::size_t i) {
      if (i == fu) return;
      const int rank = h.full_rank[i];
      if (rank < 0) {
        ++h.negative_witnesses[fu];
      } else if (reordered) {
        ranks.push_back(fold_rank[i]);
      } else {
        ranks.push_back(rank - (f_positive && h.full_rank[fu] < rank ? 1 : 0));
      }
    });
    std::sort(ranks.begin(), ranks.end());
  }
  return h;
}

}  // namespace

Result<TradeoffResult> ComputeTradeoff(const PvlData& data, int level,
                                       const TradeoffOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  if (Status s = options.Validate(); !s.ok()) return Unexpected(s);
  if (level < 0 || level >= data.num_levels()) {
    return Unexpected(Status::InvalidArgument("level outside [0, num_levels)", "level"));
  }
  if (data.size() < 2) {
    return Unexpected(Status::InvalidArgument("hold-one-out needs at least 2 faces", "data"));
  }
  PvlOptions pvl = options.pvl;
  TradeoffResult res;
  res.level = level;
  res.params.n = pvl.n;
  res.params.t = pvl.t;
  res.params.r_auto = !pvl.r.has_value();
  if (!pvl.r) {
    auto r = data.AutoRadius(pvl.n, pvl.r_auto_factor);
    if (!r) return Unexpected(r.error());
    pvl.r = *r;
  }
  res.params.r = *pvl.r;
  res.params.m = 0;
  res.folds = data.size();

  const double nan = std::numeric_limits<double>::quiet_NaN();
  const int rows = data.size();
  const HoldOut hold = ComputeHoldOut(data, level, *pvl.r);
  const int points = options.m_max - options.m_min + 1;
  res.curve.resize(static_cast<std::size_t>(points));
  for (int k = 0; k < points; ++k) {
    TradeoffPoint& pt = res.curve[static_cast<std::size_t>(k)];
    pt.m = options.m_min + k;
    for (int f = 0; f < rows; ++f) {
      const std::vector<int>& ranks = hold.rank_of_vote[static_cast<std::size_t>(f)];
      const auto votes =
          static_cast<int>(std::lower_bound(ranks.begin(), ranks.end(), pt.m) - ranks.begin());
      if (PvlDecide(votes, hold.negative_witnesses[static_cast<std::size_t>(f)] + votes, pvl.n,
                    pvl.t)) {
        ++pt.predicted_positive;
        if (data.label(f) == level) ++pt.true_positive;
      }
    }
  }

  // Variety: per fold f and m, the fold classifier's voters are the first min(m, #positives
  // of the fold) positives in the fold's margin order, then the fold's negatives in data
  // order; it is built from those faces directly (internal::ClassifierFromVoters, equal to
  // Train on data.WithoutFace(f)). Two kinds of reuse, both exact (same voters in the same
  // order give the same cover, cell for cell):
  //   * once m reaches the fold's positives, the classifier and cover no longer change;
  //   * a positive fold f that the full data does not keep at m has the full data's voters
  //     at m: one cover per m serves all of them.
  // The sample stream still depends on m and f, so every sample is that of a rebuild.
  // Beyond the level's positives every m keeps them all in every fold: those points of the
  // curve sample with the stream of m = positives, so they are equal (not sampling noise)
  // and m = auto does not pick an arbitrary m above the positives.
  const std::vector<int>& full_order = hold.full_order;
  const int positives = static_cast<int>(full_order.size());
  std::vector<int> negatives_all;
  for (int i = 0; i < rows; ++i)
    if (data.label(i) != level) negatives_all.push_back(i);
  PvlParams params = res.params;
  std::vector<std::optional<PvlCover>> full_covers(static_cast<std::size_t>(points));
  auto build = [&](const std::vector<int>& kept, const std::vector<int>& negatives) {
    return PvlCover::Build(internal::ClassifierFromVoters(data, level, params, kept, negatives),
                           options.cover);
  };
  const int dim = data.dim();
  std::vector<double> variety_sum(static_cast<std::size_t>(points), 0.0);
  std::vector<int> fold_order, fold_negatives, kept;
  for (int f = 0; f < rows; ++f) {
    if (options.cancelled && options.cancelled()) {
      return Unexpected(Status::Unavailable("trade-off computation cancelled (shutting down)"));
    }
    const bool f_positive = data.label(f) == level;
    fold_order = FoldOrder(data, hold, f);
    fold_negatives.clear();
    for (int i : negatives_all)
      if (i != f) fold_negatives.push_back(i);
    const int fold_positives = static_cast<int>(fold_order.size());
    std::optional<PvlCover> saturated;
    for (int k = 0; k < points; ++k) {
      const int m = options.m_min + k;
      const auto ku = static_cast<std::size_t>(k);
      const PvlCover* cover = nullptr;
      std::optional<PvlCover> own;
      if (f_positive && hold.full_rank[static_cast<std::size_t>(f)] >= m) {
        if (!full_covers[ku]) {
          kept.assign(full_order.begin(), full_order.begin() + m);
          auto built = build(kept, negatives_all);
          if (!built) return Unexpected(built.error());
          full_covers[ku] = std::move(*built);
        }
        cover = &*full_covers[ku];
      } else if (m >= fold_positives && saturated) {
        cover = &*saturated;
      } else {
        kept.assign(fold_order.begin(), fold_order.begin() + std::min(m, fold_positives));
        auto built = build(kept, fold_negatives);
        if (!built) return Unexpected(built.error());
        if (m >= fold_positives) {
          saturated = std::move(*built);
          cover = &*saturated;
        } else {
          own = std::move(*built);
          cover = &*own;
        }
      }
      TradeoffPoint& pt = res.curve[ku];
      if (cover->stats().empty) {
        ++pt.empty_folds;
        continue;
      }
      SampleOptions so;
      so.count = static_cast<std::size_t>(options.samples_per_fold);
      so.seed = options.seed;
      const int stream_m = std::max(1, std::min(m, positives));
      so.stream = (static_cast<std::uint64_t>(stream_m) << 32) | static_cast<std::uint64_t>(f);
      auto sampled = SampleExact(*cover, so);
      if (!sampled) return Unexpected(sampled.error());
      const Eigen::MatrixXd& x = sampled->scaled;
      if (x.rows() < 2) continue;
      double mean_var = 0.0;
      for (int j = 0; j < dim; ++j) {
        const double mu = x.col(j).mean();
        mean_var += (x.col(j).array() - mu).square().sum() / static_cast<double>(x.rows() - 1);
      }
      variety_sum[ku] += mean_var / dim;
      ++pt.variety_folds;
    }
  }
  for (int k = 0; k < points; ++k) {
    TradeoffPoint& pt = res.curve[static_cast<std::size_t>(k)];
    pt.precision = pt.predicted_positive == 0 ? nan
                                              : static_cast<double>(pt.true_positive) /
                                                    static_cast<double>(pt.predicted_positive);
    pt.variety =
        pt.variety_folds == 0 ? nan : variety_sum[static_cast<std::size_t>(k)] / pt.variety_folds;
  }
  for (const TradeoffPoint& pt : res.curve) {
    if (!(pt.precision >= options.precision_floor) || std::isnan(pt.variety)) continue;
    if (!res.auto_m ||
        pt.variety > res.curve[static_cast<std::size_t>(*res.auto_m - options.m_min)].variety) {
      res.auto_m = pt.m;
    }
  }
  if (res.auto_m) {
    res.params.m = *res.auto_m;
  } else {
    res.message = "no m in [" + std::to_string(options.m_min) + ", " +
                  std::to_string(options.m_max) + "] reaches precision " +
                  std::to_string(options.precision_floor) +
                  " with a defined variety on held-out faces";
  }
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

}  // namespace smiled
