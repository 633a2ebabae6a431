// Precision–variety trade-off (the report's §6.2; DESIGN §4). See tradeoff.h.
#include "smiled/tradeoff.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <optional>
#include <vector>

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

  std::vector<PvlData> folds;
  folds.reserve(static_cast<std::size_t>(data.size()));
  for (int f = 0; f < data.size(); ++f) folds.push_back(data.WithoutFace(f));
  // Once m reaches a fold's positives, Algorithm 1 keeps them all: the classifier and its
  // cover no longer change with m, so they are built once per fold and reused (the sample
  // stream still depends on m, so results are exactly those of a rebuild).
  std::vector<int> fold_positives(folds.size(), 0);
  for (std::size_t f = 0; f < folds.size(); ++f) {
    for (int i = 0; i < folds[f].size(); ++i) fold_positives[f] += folds[f].label(i) == level;
  }
  struct Saturated {
    std::optional<PvlClassifier> classifier;
    std::optional<PvlCover> cover;
  };
  std::vector<Saturated> saturated(folds.size());
  // Beyond the level's positives every m keeps them all in every fold: those points of the
  // curve sample with the stream of m = positives, so they are equal (not sampling noise)
  // and m = auto does not pick an arbitrary m above the positives.
  int positives = 0;
  for (int i = 0; i < data.size(); ++i) positives += data.label(i) == level;

  const int dim = data.dim();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int m = options.m_min; m <= options.m_max; ++m) {
    pvl.m = m;
    TradeoffPoint pt;
    pt.m = m;
    double variety_sum = 0.0;
    for (int f = 0; f < data.size(); ++f) {
      const auto fi = static_cast<std::size_t>(f);
      Saturated& keep_all = saturated[fi];
      const bool saturates = m >= fold_positives[fi];
      std::optional<PvlClassifier> clf = keep_all.classifier;
      if (!saturates || !clf) {
        auto trained = PvlClassifier::Train(folds[fi], level, pvl);
        if (!trained) return Unexpected(trained.error());
        clf = std::move(*trained);
      }
      if (clf->Predict(data.scaled_point(f))) {
        ++pt.predicted_positive;
        if (data.label(f) == level) ++pt.true_positive;
      }
      std::optional<PvlCover> cover = keep_all.cover;
      if (!saturates || !cover) {
        auto built = PvlCover::Build(*clf, options.cover);
        if (!built) return Unexpected(built.error());
        cover = std::move(*built);
      }
      if (saturates && !keep_all.cover) {
        keep_all.classifier = clf;
        keep_all.cover = cover;
      }
      if (cover->stats().empty) {
        ++pt.empty_folds;
        continue;
      }
      SampleOptions so;
      so.count = static_cast<std::size_t>(options.samples_per_fold);
      so.seed = options.seed;
      const int stream_m = std::max(1, std::min(m, positives));
      so.stream = (static_cast<std::uint64_t>(stream_m) << 32) | static_cast<std::uint64_t>(f);
      auto s = SampleExact(*cover, so);
      if (!s) return Unexpected(s.error());
      const Eigen::MatrixXd& x = s->scaled;
      if (x.rows() < 2) continue;
      double mean_var = 0.0;
      for (int k = 0; k < dim; ++k) {
        const double mu = x.col(k).mean();
        mean_var += (x.col(k).array() - mu).square().sum() / static_cast<double>(x.rows() - 1);
      }
      variety_sum += mean_var / dim;
      ++pt.variety_folds;
    }
    pt.precision = pt.predicted_positive == 0 ? nan
                                              : static_cast<double>(pt.true_positive) /
                                                    static_cast<double>(pt.predicted_positive);
    pt.variety = pt.variety_folds == 0 ? nan : variety_sum / pt.variety_folds;
    res.curve.push_back(pt);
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
