// Precision–variety trade-off (the report's §6.2; DESIGN §4). See tradeoff.h.
#include "smiled/tradeoff.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <optional>
#include <vector>

#include "kdtree.h"
#include "variety_grid.h"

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
  if (variety_grid_bits < 1 || variety_grid_bits > 24) {
    return Status::InvalidArgument("variety_grid_bits must be in [1, 24]", "variety_grid_bits");
  }
  if (stored_ball_points > (std::size_t{1} << 28)) {
    return Status::InvalidArgument("stored_ball_points must be <= 2^28", "stored_ball_points");
  }
  return Status::Ok();
}

namespace {

constexpr int kNever = std::numeric_limits<int>::max();  // no vote count passes PVL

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

namespace {

Status ValidateGrid(const PvlData& data, const TradeoffOptions& options) {
  if (internal::VarietyGrid::AxisBits(options.variety_grid_bits, data.dim()) * data.dim() > 24) {
    return Status::InvalidArgument("the variety grid takes at most 24 features",
                                   "variety_grid_bits");
  }
  return Status::Ok();
}

}  // namespace

Result<Eigen::MatrixXd> TradeoffVarietyGrid(const PvlData& data, const TradeoffOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return Unexpected(s);
  if (Status s = ValidateGrid(data, options); !s.ok()) return Unexpected(s);
  const internal::VarietyGrid grid(data, options.variety_grid_bits, options.seed);
  Eigen::MatrixXd out(static_cast<Eigen::Index>(grid.size()), data.dim());
  for (std::size_t p = 0; p < grid.size(); ++p) {
    for (int k = 0; k < data.dim(); ++k) out(static_cast<Eigen::Index>(p), k) = grid.point(p)[k];
  }
  return out;
}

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
  if (Status s = ValidateGrid(data, options); !s.ok()) return Unexpected(s);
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

  // Variety (tradeoff.h): the exact moments of the grid points inside each fold model's
  // region. The full-data model at m is kept as per-point witness / vote counts, updated by
  // one kept positive per m; fold f's model differs from it by a few voters (Changes), so
  // its moments are the full model's corrected at the grid points within r of those voters.
  const internal::VarietyGrid grid(data, options.variety_grid_bits, options.seed);
  const std::size_t cells = grid.size();
  const double r = *pvl.r;
  const std::vector<int>& full_order = hold.full_order;
  const int positives = static_cast<int>(full_order.size());
  // The grid points within r of each face, stored when they fit the budget, else
  // enumerated whenever asked.
  std::size_t candidates = 0;
  for (int i = 0; i < rows && candidates <= options.stored_ball_points; ++i) {
    candidates += grid.CandidatesWithin(data.scaled_point(i), r);
  }
  const bool stored = candidates <= options.stored_ball_points;
  std::vector<std::size_t> ball_begin;
  std::vector<std::uint32_t> ball_points;
  if (stored) {
    ball_begin.reserve(static_cast<std::size_t>(rows) + 1);
    for (int i = 0; i < rows; ++i) {
      ball_begin.push_back(ball_points.size());
      grid.ForEachWithin(data.scaled_point(i), r, [&](std::size_t p) {
        ball_points.push_back(static_cast<std::uint32_t>(p));
      });
    }
    ball_begin.push_back(ball_points.size());
  }
  auto for_ball = [&](int face, auto&& f) {
    if (stored) {
      const auto fu = static_cast<std::size_t>(face);
      for (std::size_t k = ball_begin[fu]; k < ball_begin[fu + 1]; ++k) f(ball_points[k]);
    } else {
      grid.ForEachWithin(data.scaled_point(face), r, f);
    }
  };
  // PVL as a table: PvlDecide(v, w) iff v >= min_votes[w] (v / w is monotone in v).
  std::vector<int> min_votes(static_cast<std::size_t>(rows) + 1, kNever);
  for (int w = 0; w <= rows; ++w) {
    // v / w <= t - 2 / w fails PvlDecide whatever the rounding: start just below t * w.
    for (int v = std::max(0, static_cast<int>(pvl.t * w) - 2); v <= w; ++v) {
      if (PvlDecide(v, w, pvl.n, pvl.t)) {
        min_votes[static_cast<std::size_t>(w)] = v;
        break;
      }
    }
  }
  // Per grid point the full model's witnesses and votes; inside iff votes >= min_votes.
  struct Count {
    int witnesses = 0;
    int votes = 0;
  };
  std::vector<Count> count(cells);
  auto decide = [&](int v, int w) { return v >= min_votes[static_cast<std::size_t>(w)]; };
  auto inside = [&](std::size_t p) { return decide(count[p].votes, count[p].witnesses); };
  internal::VarietyGrid::Moments full = grid.EmptyMoments();
  const int first_kept = std::min(options.m_min, positives);
  for (int i = 0; i < rows; ++i) {
    const bool positive = data.label(i) == level;
    if (positive && hold.full_rank[static_cast<std::size_t>(i)] >= first_kept) continue;
    for_ball(i, [&](std::size_t p) {
      ++count[p].witnesses;
      count[p].votes += positive ? 1 : 0;
    });
  }
  for (std::size_t p = 0; p < cells; ++p) {
    if (inside(p)) grid.Add(p, &full);
  }
  // Negative folds whose held-out face is the nearest negative of some positives reorder
  // the positives: their margin order, as fold ranks indexed by full rank.
  std::vector<std::vector<int>> fold_rank(static_cast<std::size_t>(rows));
  for (int f = 0; f < rows; ++f) {
    if (hold.moved[static_cast<std::size_t>(f)].empty()) continue;
    const std::vector<int> order = FoldOrder(data, hold, f);
    std::vector<int>& rank = fold_rank[static_cast<std::size_t>(f)];
    rank.resize(order.size());
    for (std::size_t k = 0; k < order.size(); ++k) {
      rank[static_cast<std::size_t>(hold.full_rank[static_cast<std::size_t>(order[k])])] =
          static_cast<int>(k);
    }
  }
  internal::VarietyGrid::Moments fold = grid.EmptyMoments();
  auto flip = [&](std::size_t p, bool now) {
    if (now == inside(p)) return;
    if (now) {
      grid.Add(p, &fold);
    } else {
      grid.Remove(p, &fold);
    }
  };
  // What removing one voter (positive or not) does at grid point p: +1 it enters the
  // region, -1 it leaves, 0 no change.
  auto removal_effect = [&](std::size_t p, bool positive) {
    const Count& c = count[p];
    if (c.witnesses == 0) return 0;
    return static_cast<int>(decide(c.votes - (positive ? 1 : 0), c.witnesses - 1)) -
           static_cast<int>(decide(c.votes, c.witnesses));
  };
  // With stored balls, removal[f] = the moments the full model gains without voter f (the
  // effects over f's ball), kept up to date as the full model grows: a point's effects
  // change only when its counts do, and then only for the faces whose ball holds it.
  std::vector<internal::VarietyGrid::Moments> removal;
  std::vector<std::size_t> owner_begin;
  std::vector<std::uint32_t> owners;  // per grid point: the faces whose ball holds it
  if (stored) {
    owner_begin.assign(cells + 1, 0);
    for (std::uint32_t p : ball_points) ++owner_begin[p + 1];
    for (std::size_t p = 0; p < cells; ++p) owner_begin[p + 1] += owner_begin[p];
    owners.resize(ball_points.size());
    std::vector<std::size_t> fill(owner_begin.begin(), owner_begin.end() - 1);
    removal.assign(static_cast<std::size_t>(rows), grid.EmptyMoments());
    for (int f = 0; f < rows; ++f) {
      const bool positive = data.label(f) == level;
      for_ball(f, [&](std::size_t p) {
        owners[fill[p]++] = static_cast<std::uint32_t>(f);
        grid.Accumulate(p, removal_effect(p, positive), &removal[static_cast<std::size_t>(f)]);
      });
    }
  }
  auto keep_positive = [&](int g) {  // the full model keeps positive g too
    for_ball(g, [&](std::size_t p) {
      const bool was = inside(p);
      const int negative_before = stored ? removal_effect(p, false) : 0;
      const int positive_before = stored ? removal_effect(p, true) : 0;
      ++count[p].witnesses;
      ++count[p].votes;
      const bool now = inside(p);
      if (now != was) {
        if (now) {
          grid.Add(p, &full);
        } else {
          grid.Remove(p, &full);
        }
      }
      if (!stored) return;
      const int dn = removal_effect(p, false) - negative_before;
      const int dp = removal_effect(p, true) - positive_before;
      if (dn == 0 && dp == 0) return;
      for (std::size_t o = owner_begin[p]; o < owner_begin[p + 1]; ++o) {
        const std::uint32_t f = owners[o];
        grid.Accumulate(p, data.label(static_cast<int>(f)) == level ? dp : dn, &removal[f]);
      }
    });
  };
  auto without = [&](int f) {  // fold = the full model without voter f
    fold = full;
    if (stored) {
      grid.Plus(removal[static_cast<std::size_t>(f)], &fold);
      return;
    }
    const int positive = data.label(f) == level ? 1 : 0;
    for_ball(f, [&](std::size_t p) {
      flip(p, decide(count[p].votes - positive, count[p].witnesses - 1));
    });
  };
  // Negative folds that reorder the positives differ from the full model by several voters.
  struct Change {
    int face;
    int sign;  // -1: a voter of the full model only, +1: of the fold model only
    bool positive;
  };
  std::vector<Change> changes;
  std::vector<std::uint32_t> mark(cells, 0);
  std::vector<int> dw(cells, 0), dv(cells, 0);
  std::vector<std::uint32_t> touched;
  std::uint32_t stamp = 0;
  auto with_changes = [&]() {
    fold = full;
    ++stamp;
    for (const Change& c : changes) {
      for_ball(c.face, [&](std::size_t p) {
        if (mark[p] != stamp) {
          mark[p] = stamp;
          dw[p] = dv[p] = 0;
          touched.push_back(static_cast<std::uint32_t>(p));
        }
        dw[p] += c.sign;
        dv[p] += c.positive ? c.sign : 0;
      });
    }
    for (std::uint32_t p : touched)
      flip(p, decide(count[p].votes + dv[p], count[p].witnesses + dw[p]));
    touched.clear();
  };
  // Per fold of the curve points k - 1 and k: the fold's variance, kEmptyFold, or NaN (one
  // grid point); summed in fold order once both are complete.
  constexpr double kEmptyFold = -1.0;
  std::vector<std::vector<double>> outcome(2, std::vector<double>(static_cast<std::size_t>(rows)));
  std::vector<double> variety_sum(static_cast<std::size_t>(points), 0.0);
  auto record = [&](int k, int f) {
    outcome[static_cast<std::size_t>(k % 2)][static_cast<std::size_t>(f)] =
        fold.count == 0   ? kEmptyFold
        : fold.count == 1 ? nan
                          : grid.MeanVariance(fold);
  };
  auto finish = [&](int k) {
    TradeoffPoint& pt = res.curve[static_cast<std::size_t>(k)];
    for (double v : outcome[static_cast<std::size_t>(k % 2)]) {
      if (v == kEmptyFold) {
        ++pt.empty_folds;
      } else if (!std::isnan(v)) {
        variety_sum[static_cast<std::size_t>(k)] += v;
        ++pt.variety_folds;
      }
    }
  };
  // Step k holds the full model at m = m_min + k. A positive fold f that the full model
  // keeps, at an m < P, keeps the next positive instead of f: it is the full model at m + 1
  // without f, recorded at step k + 1 (hence one step past the curve).
  for (int k = 0; k <= points; ++k) {
    if (k < points && options.cancelled && options.cancelled()) {
      return Unexpected(Status::Unavailable("trade-off computation cancelled (shutting down)"));
    }
    const int m = options.m_min + k;
    if (k > 0 && m - 1 < positives) {
      keep_positive(full_order[static_cast<std::size_t>(m - 1)]);
      for (int f = 0; f < rows; ++f) {
        if (data.label(f) != level || hold.full_rank[static_cast<std::size_t>(f)] >= m - 1)
          continue;
        without(f);
        record(k - 1, f);
      }
    }
    if (k > 0) finish(k - 1);
    if (k == points) break;
    for (int f = 0; f < rows; ++f) {
      const auto fu = static_cast<std::size_t>(f);
      if (data.label(f) == level) {
        if (hold.full_rank[fu] >= m) {
          fold = full;  // f is not a voter at this m
        } else if (m >= positives) {
          without(f);
        } else {
          continue;  // recorded at the next step
        }
      } else if (fold_rank[fu].empty()) {
        without(f);
      } else {
        changes.assign(1, {f, -1, false});
        const std::vector<int>& rank = fold_rank[fu];
        for (std::size_t j = 0; j < rank.size(); ++j) {
          const bool in_full = static_cast<int>(j) < m, in_fold = rank[j] < m;
          if (in_full != in_fold) changes.push_back({full_order[j], in_fold ? 1 : -1, true});
        }
        with_changes();
      }
      record(k, f);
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
  ChooseAutoM(options.precision_floor, &res);
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

void ChooseAutoM(double precision_floor, TradeoffResult* curve) {
  curve->auto_m.reset();
  curve->params.m = 0;
  curve->message.clear();
  const TradeoffPoint* best = nullptr;
  for (const TradeoffPoint& pt : curve->curve) {
    if (!(pt.precision >= precision_floor) || std::isnan(pt.variety)) continue;
    if (!best || pt.variety > best->variety) best = &pt;  // strict: ties go to the smaller m
  }
  if (best) {
    curve->auto_m = best->m;
    curve->params.m = best->m;
  } else {
    const int lo = curve->curve.empty() ? 0 : curve->curve.front().m;
    const int hi = curve->curve.empty() ? 0 : curve->curve.back().m;
    curve->message = "no m in [" + std::to_string(lo) + ", " + std::to_string(hi) +
                     "] reaches precision " + std::to_string(precision_floor) +
                     " with a defined variety on held-out faces";
  }
}

}  // namespace smiled
