// The in-process survey loop of `smiled simulate --policy` (survey_loop.h).
#include "server/simulate/survey_loop.h"

#include <algorithm>
#include <set>
#include <utility>

#include <fmt/format.h>

#include "server/storage/store.h"
#include "smiled/random.h"

namespace smiled::server::simulate {
namespace {

enum Stream : std::uint64_t { kLoopRaterStream = 21, kLoopAnswerStream = 22 };

class Loop {
 public:
  Loop(const SurveyLoopOptions& o, storage::Store& store) : o_(o), store_(store) {}

  Result<std::vector<SurveyLoopCheckpoint>> Run(
      const std::function<void(const SurveyLoopCheckpoint&)>& on_checkpoint) {
    std::vector<std::int64_t> marks = o_.checkpoints;
    if (marks.empty()) {
      for (std::int64_t n = 1000; n < o_.responses; n += 1000) marks.push_back(n);
      marks.push_back(o_.responses);
    }
    std::sort(marks.begin(), marks.end());
    const std::set<std::int64_t> checkpoints(marks.begin(), marks.end());
    std::vector<SurveyLoopCheckpoint> out;
    Rng raters = MakeRng(o_.seed, kLoopRaterStream);
    Rng answers = MakeRng(o_.seed, kLoopAnswerStream);
    std::int64_t total = 0;
    for (std::int64_t p = 1; total < o_.responses; ++p) {
      const std::string participant = fmt::format("sim-p{:04}", p);
      const double bias = o_.rater_bias_sd * StandardNormal(raters);
      const double scale = UniformReal(raters, 0.7, 1.3);
      const auto count = 8 + static_cast<std::int64_t>(UniformIndex(raters, 7));
      for (std::int64_t k = 0; k < count && total < o_.responses; ++k) {
        const Model* served = o_.policy == "adaptive" ? model_.get() : nullptr;
        auto picks = AdaptiveSurveyNext(store_, served, o_.adaptive, participant, 1);
        if (!picks) return Unexpected(picks.error());
        if (picks->empty()) break;
        const storage::Face& face = picks->front().face.face;
        storage::Response r;
        r.id = fmt::format("00000000-0000-4000-8000-{:012x}", total + 1);
        r.face_id = face.id;
        r.participant_id = participant;
        r.quality =
            SimulatedQuality(PerceivedHappiness(face.features), bias, scale, o_.noise_sd, answers);
        r.intent = "happy";
        r.created_at = "2026-03-02T09:00:00Z";
        if (auto st = store_.InsertResponses({std::move(r)}); !st) return Unexpected(st.error());
        ++total;
        const bool mark = checkpoints.count(total) != 0;
        if (total % o_.retrain_every == 0 || mark) {
          if (Status st = Retrain(); !st.ok()) return Unexpected(st);
        }
        if (mark) {
          auto c = Checkpoint(total);
          if (!c) return Unexpected(c.error());
          if (on_checkpoint) on_checkpoint(*c);
          out.push_back(std::move(*c));
        }
      }
    }
    return out;
  }

 private:
  Status Retrain() {
    auto snap = store_.ReadTrainingSnapshot();
    if (!snap) return snap.error();
    if (snap->fingerprint == trained_on_) return Status::Ok();
    trained_on_ = snap->fingerprint;
    const ModelStamp stamp{version_ + 1, "2026-03-02T09:00:00Z",
                           ModelFingerprint(*snap, o_.training)};
    ModelVersion v = TrainModel(*snap, o_.training, stamp);
    if (v.outcome == TrainOutcome::kPublished) {
      model_ = std::move(v.model);
      ++version_;
    } else {
      note_ = fmt::format("training: {}: {}", TrainOutcomeName(v.outcome), v.reason);
    }
    return Status::Ok();
  }

  Result<SurveyLoopCheckpoint> Checkpoint(std::int64_t total) {
    SurveyLoopCheckpoint c;
    c.responses = total;
    auto faces = store_.ListFaces();
    if (!faces) return Unexpected(faces.error());
    c.faces = static_cast<std::int64_t>(faces->size());
    for (const auto& f : *faces) {
      if (!storage::IsAdaptiveLabel(f.face.label)) continue;
      ++c.adaptive_faces;
      c.adaptive_responses += f.aggregate.n;
    }
    c.model_version = model_ ? model_->version() : 0;
    if (!model_) {
      c.note = note_.empty() ? "no model yet" : note_;
    } else if (model_->perception() == nullptr) {
      c.note = "the model has no perception model";
    } else {
      auto report = MeasureFidelity(*model_, o_.fidelity);
      if (report) {
        c.fidelity = std::move(*report);
      } else {
        c.note = report.error().ToString();
      }
    }
    return c;
  }

  const SurveyLoopOptions& o_;
  storage::Store& store_;
  std::shared_ptr<const Model> model_;
  std::int64_t version_ = 0;
  std::string trained_on_;
  std::string note_;
};

}  // namespace

Status SurveyLoopOptions::Validate() const {
  if (policy != "sweep" && policy != "adaptive") {
    return Status::InvalidArgument("must be sweep or adaptive", "policy");
  }
  if (responses < 1 || responses > 1000000) {
    return Status::InvalidArgument("must be in 1..1000000", "responses");
  }
  if (retrain_every < 1) return Status::InvalidArgument("must be >= 1", "retrain_every");
  for (std::int64_t c : checkpoints) {
    if (c < 1 || c > responses) {
      return Status::InvalidArgument("each must be in 1..responses", "checkpoints");
    }
  }
  if (db_path.empty()) return Status::InvalidArgument("is required", "db_path");
  if (Status s = fidelity.Validate(); !s.ok()) return s;
  return training.Validate();
}

Result<std::vector<SurveyLoopCheckpoint>> RunSurveyLoop(
    const SurveyLoopOptions& options,
    const std::function<void(const SurveyLoopCheckpoint&)>& on_checkpoint) {
  if (Status s = options.Validate(); !s.ok()) return Unexpected(s);
  storage::StoreOptions so;
  so.path = options.db_path;
  so.synchronous = storage::Synchronous::kNormal;
  so.quick_check = false;
  auto store = storage::Store::Open(so);
  if (!store) return Unexpected(store.error());
  auto counts = (*store)->GetCounts();
  if (!counts) return Unexpected(counts.error());
  if (counts->faces != 0) {
    return Unexpected(Status::InvalidArgument("the scratch database must be empty", "db_path"));
  }
  if (auto up = (*store)->UpsertFaces(DefaultStimulusSweep()); !up) return Unexpected(up.error());
  Loop loop(options, **store);
  auto result = loop.Run(on_checkpoint);
  (*store)->Close();
  return result;
}

std::string RenderCheckpoint(const std::string& policy, const SurveyLoopCheckpoint& c) {
  std::string out = fmt::format(
      "policy={} responses={} faces={} adaptive_faces={} adaptive_responses={} model=v{}\n", policy,
      c.responses, c.faces, c.adaptive_faces, c.adaptive_responses, c.model_version);
  if (!c.fidelity) return out + "  (no fidelity: " + c.note + ")\n";
  for (const LevelFidelity& level : c.fidelity->levels) {
    // settings[1]: region = pvl at the default c, the default calibrated call.
    const SettingFidelity& s = level.settings.at(1);
    if (s.empty) {
      out += fmt::format("  {:<8} empty region: {}\n", level.label, s.message);
      continue;
    }
    out += fmt::format(
        "  {:<8} true_precision={:.3f} variety={:.4f} mean_confidence={:.3f} samples={}\n",
        level.label, s.true_precision, s.variety, s.mean_confidence, s.samples);
  }
  return out;
}

}  // namespace smiled::server::simulate
