// The adaptive survey's picks (adaptive_survey.h, DESIGN §12).
#include "server/survey/adaptive_survey.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <set>
#include <utility>

#include <fmt/format.h>

namespace smiled::server {
namespace {

// SplitMix64's finaliser, chained: a seed from several words (not for security).
std::uint64_t Mix(std::uint64_t h, std::uint64_t v) {
  std::uint64_t z = h ^ (v + 0x9e3779b97f4a7c15ULL + (h << 6) + (h >> 2));
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

std::uint64_t HashText(std::uint64_t h, const std::string& s) {
  for (unsigned char c : s) h = Mix(h, c);
  return Mix(h, s.size());
}

// The raw point of box coordinates `u` (row of the unit cube) and back.
FeatureVector FromBox(const Scaling& s, const Eigen::MatrixXd& u, Eigen::Index row) {
  FeatureVector raw;
  for (int k = 0; k < kNumFeatures; ++k) {
    raw[k] = s.lower(k) + u(row, k) * (s.upper(k) - s.lower(k));
  }
  return raw;
}

Eigen::RowVectorXd ToBox(const Scaling& s, const FeatureVector& raw) {
  Eigen::RowVectorXd u(kNumFeatures);
  for (int k = 0; k < kNumFeatures; ++k) {
    const double w = s.upper(k) - s.lower(k);
    u(k) = w > 0.0 ? (raw[k] - s.lower(k)) / w : 0.0;
  }
  return u;
}

class Picker {
 public:
  Picker(storage::Store& store, const Model& model, const AdaptiveSurveyOptions& options,
         const std::string& participant, storage::SurveyCandidates candidates,
         const SurveyHandouts::Held& held)
      : store_(store),
        model_(model),
        o_(options),
        participant_(participant),
        c_(std::move(candidates)),
        chosen_(held.elsewhere) {
    const Scaling& s = model_.scaling();
    taken_.resize(static_cast<Eigen::Index>(c_.faces.size()), kNumFeatures);
    for (std::size_t i = 0; i < c_.faces.size(); ++i) {
      taken_.row(static_cast<Eigen::Index>(i)) = ToBox(s, c_.faces[i].face.features);
      if (storage::IsAdaptiveLabel(c_.faces[i].face.label)) ++adaptive_;
      if (c_.faces[i].face.label == label_) ++this_model_;
    }
    // The faces the participant may get, valued by a(x)/(n+1); those the holder holds, in
    // the order it was handed them.
    std::map<std::string, std::size_t> rank;
    for (std::size_t r = 0; r < held.mine.size(); ++r) rank.emplace(held.mine[r], r);
    std::vector<std::pair<std::size_t, std::size_t>> mine;  // (rank, unrated entry)
    for (std::size_t u = 0; u < c_.unrated.size(); ++u) {
      const auto& f = c_.faces[c_.unrated[u]];
      existing_value_.push_back(RatingValue(Value(f.face.features), f.aggregate.n));
      if (auto it = rank.find(f.face.id); it != rank.end()) mine.emplace_back(it->second, u);
    }
    std::sort(mine.begin(), mine.end());
    for (const auto& [r, u] : mine) mine_.push_back(u);
    const std::uint64_t seed =
        HashText(Mix(Mix(0x5e1ed, static_cast<std::uint64_t>(model_.version())),
                     static_cast<std::uint64_t>(c_.rated)),
                 participant_);
    box_ = UnitBoxCandidates(o_.candidates, kNumFeatures, seed);
    Eigen::MatrixXd raw(box_.rows(), kNumFeatures);
    for (Eigen::Index i = 0; i < box_.rows(); ++i) {
      const FeatureVector p = FromBox(s, box_, i);
      for (int k = 0; k < kNumFeatures; ++k) raw(i, k) = p[k];
    }
    Eigen::VectorXd mean, sd;
    model_.perception()->PredictBatch(s.ForwardRows(raw), &mean, &sd);
    new_value_.resize(static_cast<std::size_t>(box_.rows()));
    for (Eigen::Index i = 0; i < box_.rows(); ++i) {
      new_value_[static_cast<std::size_t>(i)] =
          AcquisitionValue({mean(i), sd(i)}, model_.boundaries(), o_.rule);
    }
    offset_ = static_cast<double>(HashText(0x0ff5e7, participant_) >> 11) * 0x1.0p-53;
  }

  Result<std::vector<SurveyPick>> Run(int count) {
    std::vector<SurveyPick> picks;
    for (int i = 0; i < count; ++i) {
      const std::int64_t j = c_.rated + i;
      std::optional<SurveyPick> pick = MinePick(j);
      if (!pick && IsSweepPick(j, o_.sweep_share, offset_)) pick = SweepPick(/*sweep_only=*/true);
      if (!pick) {
        auto adaptive = AdaptivePick(j);
        if (!adaptive) return Unexpected(adaptive.error());
        pick = std::move(*adaptive);
      }
      if (!pick) pick = SweepPick(/*sweep_only=*/false);
      if (!pick) break;
      chosen_.insert(pick->face.face.id);
      picks.push_back(std::move(*pick));
    }
    return picks;
  }

 private:
  double Value(const FeatureVector& raw) const {
    const Eigen::VectorXd x = model_.scaling().Forward(Eigen::VectorXd(raw));
    return AcquisitionValue(model_.perception()->Predict(x.data()), model_.boundaries(), o_.rule);
  }

  bool Free(const storage::FaceWithAggregate& f) const { return chosen_.count(f.face.id) == 0; }

  // Pick j from the holder's own faces (Held::mine, in their order) that the participant has
  // not rated, as the sweep policy does (a tablet asking again gets its faces again, even when
  // other ratings changed the values meanwhile). Its kind is that of pick j's place, so that
  // the answer repeats the one that handed the faces out: sweep where IsSweepPick(j) (an
  // adaptive face excepted), else an existing face with its value.
  std::optional<SurveyPick> MinePick(std::int64_t j) const {
    for (std::size_t u : mine_) {
      const auto& f = c_.faces[c_.unrated[u]];
      if (!Free(f)) continue;
      if (IsSweepPick(j, o_.sweep_share, offset_) && !storage::IsAdaptiveLabel(f.face.label)) {
        return SurveyPick{f, SurveyPickKind::kSweep, 0.0};
      }
      return SurveyPick{f, SurveyPickKind::kExisting, existing_value_[u]};
    }
    return std::nullopt;
  }

  // The first unrated face in least-rated order (non-adaptive only when sweep_only).
  std::optional<SurveyPick> SweepPick(bool sweep_only) const {
    for (std::size_t idx : c_.unrated) {
      const auto& f = c_.faces[idx];
      if (!Free(f) || (sweep_only && storage::IsAdaptiveLabel(f.face.label))) continue;
      return SurveyPick{f, SurveyPickKind::kSweep, 0.0};
    }
    return std::nullopt;
  }

  Result<std::optional<SurveyPick>> AdaptivePick(std::int64_t j) {
    // The best unrated face (ties: the least-rated order).
    std::optional<std::size_t> best;
    for (std::size_t u = 0; u < c_.unrated.size(); ++u) {
      if (!Free(c_.faces[c_.unrated[u]])) continue;
      if (!best || existing_value_[u] > existing_value_[*best]) best = u;
    }
    const double existing =
        best ? existing_value_[*best] : -std::numeric_limits<double>::infinity();
    while (adaptive_ < o_.max_faces && this_model_ < o_.faces_per_model) {
      auto cand = BestSeparated(box_, new_value_, taken_, o_.min_distance);
      if (!cand || !(new_value_[static_cast<std::size_t>(*cand)] > existing)) break;
      const double value = new_value_[static_cast<std::size_t>(*cand)];
      new_value_[static_cast<std::size_t>(*cand)] = -std::numeric_limits<double>::infinity();
      auto made = Create(*cand, j);
      if (!made) return Unexpected(made.error());
      if (*made) {
        (*made)->value = value;
        return made;
      }
    }
    if (!best) return std::optional<SurveyPick>{};
    return std::optional<SurveyPick>(
        SurveyPick{c_.faces[c_.unrated[*best]], SurveyPickKind::kExisting, existing_value_[*best]});
  }

  // Creates the face of candidate `cand` (or finds the face that another call put there).
  Result<std::optional<SurveyPick>> Create(Eigen::Index cand, std::int64_t j) {
    const Scaling& s = model_.scaling();
    storage::AdaptiveFaceRequest r;
    r.face.features = FromBox(s, box_, cand);
    const std::uint64_t h = HashText(Mix(Mix(0xada, static_cast<std::uint64_t>(model_.version())),
                                         static_cast<std::uint64_t>(j)),
                                     participant_);
    r.face.id = fmt::format("adaptive-{:016x}", h);
    r.face.label = label_;
    r.min_distance = o_.min_distance;
    r.max_faces = o_.max_faces;
    r.max_same_label = o_.faces_per_model;
    r.distance = [s](const FeatureVector& a, const FeatureVector& b) {
      return BoxDistance(s, a, b);
    };
    auto made = store_.CreateAdaptiveFace(r);
    if (!made) return Unexpected(made.error());
    adaptive_ = made->adaptive_faces;
    this_model_ = made->same_label;
    if (made->id.empty()) return std::optional<SurveyPick>{};
    auto face = store_.GetFace(made->id);
    if (!face) return Unexpected(face.error());
    // Remember it as taken whether it is ours or another call's.
    taken_.conservativeResize(taken_.rows() + 1, Eigen::NoChange);
    taken_.row(taken_.rows() - 1) = ToBox(s, face->face.features);
    if (made->created) {
      return std::optional<SurveyPick>(SurveyPick{*face, SurveyPickKind::kCreated, 0.0});
    }
    // Another call's face at this spot: ours to hand out if the participant has not rated it.
    const bool unrated = std::any_of(c_.unrated.begin(), c_.unrated.end(), [&](std::size_t idx) {
      return c_.faces[idx].face.id == made->id;
    });
    const bool fresh = std::none_of(c_.faces.begin(), c_.faces.end(),
                                    [&](const auto& f) { return f.face.id == made->id; });
    if ((unrated || fresh) && chosen_.count(made->id) == 0) {
      return std::optional<SurveyPick>(SurveyPick{*face, SurveyPickKind::kExisting, 0.0});
    }
    return std::optional<SurveyPick>{};
  }

  storage::Store& store_;
  const Model& model_;
  const AdaptiveSurveyOptions& o_;
  const std::string& participant_;
  storage::SurveyCandidates c_;
  std::vector<std::size_t> mine_;  // c_.unrated entries the holder holds, in its order
  Eigen::MatrixXd taken_;          // box points of every face known (+ created here)
  std::int64_t adaptive_ = 0;
  // The label of the faces created under this model version, and how many have it.
  const std::string label_ = fmt::format("adaptive (model v{})", model_.version());
  std::int64_t this_model_ = 0;
  std::vector<double> existing_value_;  // per c_.unrated entry
  Eigen::MatrixXd box_;                 // candidate points, box units
  std::vector<double> new_value_;       // per candidate; -inf once tried
  double offset_ = 0.0;
  std::set<std::string> chosen_;  // picked by this call, or held by another hand-out
};

}  // namespace

Result<AdaptiveSurveyOptions> AdaptiveSurveyOptions::FromConfig(const ServeConfig& config) {
  AdaptiveSurveyOptions o;
  o.sweep_share = config.survey_sweep_share;
  o.max_faces = config.adaptive_max_faces;
  o.faces_per_model = config.adaptive_faces_per_model;
  o.min_distance = config.adaptive_min_distance;
  o.candidates = config.adaptive_candidates;
  auto rule = ParseAcquisitionRule(config.adaptive_rule);
  if (!rule) return Unexpected(Status::InvalidArgument(rule.error().message(), "--adaptive-rule"));
  o.rule = *rule;
  return o;
}

std::string_view SurveyPickKindName(SurveyPickKind kind) {
  switch (kind) {
    case SurveyPickKind::kExisting:
      return "existing";
    case SurveyPickKind::kCreated:
      return "created";
    case SurveyPickKind::kSweep:
      break;
  }
  return "sweep";
}

double BoxDistance(const Scaling& scaling, const FeatureVector& a, const FeatureVector& b) {
  return (ToBox(scaling, a) - ToBox(scaling, b)).norm();
}

Result<std::vector<SurveyPick>> AdaptiveSurveyNext(storage::Store& store, const Model* model,
                                                   const AdaptiveSurveyOptions& options,
                                                   const std::string& participant_id, int count,
                                                   const SurveyHandouts::Held& held,
                                                   std::int64_t* remaining) {
  if (model == nullptr || model->perception() == nullptr) {
    auto next = store.SurveyNextFor(participant_id, count, held.mine, held.elsewhere);
    if (!next) return Unexpected(next.error());
    if (remaining != nullptr) *remaining = next->remaining;
    std::vector<SurveyPick> picks;
    for (auto& f : next->faces) picks.push_back({std::move(f), SurveyPickKind::kSweep, 0.0});
    return picks;
  }
  auto candidates = store.ReadSurveyCandidates(participant_id);
  if (!candidates) return Unexpected(candidates.error());
  const auto unrated = static_cast<std::int64_t>(candidates->unrated.size());
  Picker picker(store, *model, options, participant_id, std::move(*candidates), held);
  auto picks = picker.Run(count);
  if (picks && remaining != nullptr) {
    *remaining = unrated + std::count_if(picks->begin(), picks->end(), [](const SurveyPick& p) {
                   return p.kind == SurveyPickKind::kCreated;
                 });
  }
  return picks;
}

}  // namespace smiled::server
