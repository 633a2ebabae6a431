// The adaptive survey (server/survey/adaptive_survey.h, DESIGN §12): its safeguards (share
// of sweep picks, bound, minimum distance, box, determinism), no face twice per participant,
// no duplicate stimuli under 8 concurrent threads, the sweep order without a model, and a
// lease holder's own faces first.
#include "server/survey/adaptive_survey.h"

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <catch2/catch.hpp>

#include "server/simulate/fidelity.h"
#include "server/simulate/simulate.h"

using namespace smiled;
using namespace smiled::server;

namespace {

// A model trained once on the simulated survey (a few seconds), shared by the tests.
const Model& SurveyModel() {
  static const std::shared_ptr<const Model> model = [] {
    auto survey = simulate::Simulate();
    REQUIRE(survey);
    auto m = simulate::TrainOnSurvey(*survey);
    REQUIRE(m);
    REQUIRE((*m)->perception() != nullptr);
    return *m;
  }();
  return *model;
}

// A scratch store holding the 64 sweep faces (no responses).
class SweepStore {
 public:
  SweepStore() {
    std::string tmpl = (std::filesystem::temp_directory_path() / "smiled-adaptive-XXXXXX").string();
    REQUIRE(mkdtemp(tmpl.data()) != nullptr);
    dir_ = tmpl;
    storage::StoreOptions o;
    o.path = dir_ + "/smiled.db";
    o.synchronous = storage::Synchronous::kNormal;
    auto s = storage::Store::Open(o);
    REQUIRE(s);
    store_ = std::move(*s);
    REQUIRE(store_->UpsertFaces(simulate::DefaultStimulusSweep()));
  }
  ~SweepStore() {
    store_.reset();
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  storage::Store& operator*() { return *store_; }
  storage::Store* operator->() { return store_.get(); }

 private:
  std::string dir_;
  std::unique_ptr<storage::Store> store_;
};

int response_counter = 0;

// Stores one rating of `face_id` by `participant`.
void Rate(storage::Store& store, const std::string& participant, const std::string& face_id,
          int quality = 4) {
  storage::Response r;
  r.id = fmt::format("00000000-0000-4000-8000-{:012x}", ++response_counter);
  r.face_id = face_id;
  r.participant_id = participant;
  r.quality = quality;
  r.intent = "happy";
  r.created_at = "2026-12-19T10:00:00Z";
  REQUIRE(store.InsertResponses({r}));
}

std::vector<SurveyPick> Next(storage::Store& store, const AdaptiveSurveyOptions& o,
                             const std::string& participant, int count) {
  auto picks = AdaptiveSurveyNext(store, &SurveyModel(), o, participant, count);
  REQUIRE(picks);
  return *picks;
}

std::vector<std::string> Ids(const std::vector<SurveyPick>& picks) {
  std::vector<std::string> ids;
  for (const auto& p : picks) ids.push_back(p.face.face.id);
  return ids;
}

// Every pair of stored faces at least `min_distance` apart (box units) with adaptive ones
// inside the box; returns the number of adaptive faces.
std::int64_t CheckStimuli(storage::Store& store, double min_distance) {
  auto faces = store.ListFaces();
  REQUIRE(faces);
  const Scaling& s = SurveyModel().scaling();
  std::int64_t adaptive = 0;
  for (std::size_t i = 0; i < faces->size(); ++i) {
    const auto& a = (*faces)[i].face;
    if (!storage::IsAdaptiveLabel(a.label)) continue;
    ++adaptive;
    CHECK(a.id.rfind("adaptive-", 0) == 0);
    for (int k = 0; k < kNumFeatures; ++k) {
      CHECK(a.features[k] >= s.lower(k));
      CHECK(a.features[k] <= s.upper(k));
    }
    for (std::size_t j = 0; j < faces->size(); ++j) {
      if (j == i) continue;
      INFO(a.id << " vs " << (*faces)[j].face.id);
      CHECK(BoxDistance(s, a.features, (*faces)[j].face.features) >= min_distance);
    }
  }
  return adaptive;
}

}  // namespace

TEST_CASE("adaptive survey: the share of sweep picks is kept", "[adaptive]") {
  SweepStore store;
  AdaptiveSurveyOptions o;  // 20 %
  for (const char* participant : {"p-a", "p-b", "p-c"}) {
    const auto picks = Next(*store, o, participant, 50);
    REQUIRE(picks.size() == 50);
    int sweep = 0;
    for (const auto& p : picks) {
      if (p.kind == SurveyPickKind::kSweep) {
        ++sweep;
        CHECK_FALSE(storage::IsAdaptiveLabel(p.face.face.label));
      }
    }
    CHECK(sweep == 10);  // exactly 20 % of 50 (no fallback needed: sweep faces remain)
  }
  o.sweep_share = 0.5;
  const auto half = Next(*store, o, "p-half", 20);
  int sweep = 0;
  for (const auto& p : half) sweep += p.kind == SurveyPickKind::kSweep;
  CHECK(sweep == 10);
}

TEST_CASE("adaptive survey: new stimuli are bounded, apart and inside the box", "[adaptive]") {
  SweepStore store;
  AdaptiveSurveyOptions o;
  o.max_faces = 7;
  o.min_distance = 0.12;
  int created = 0;
  for (int p = 0; p < 12; ++p) {
    for (const auto& pick : Next(*store, o, fmt::format("p-{}", p), 6)) {
      created += pick.kind == SurveyPickKind::kCreated;
      if (pick.kind == SurveyPickKind::kCreated) {
        CHECK(pick.face.face.label == fmt::format("adaptive (model v{})", SurveyModel().version()));
        CHECK(pick.face.aggregate.n == 0);
      }
    }
  }
  CHECK(created == 7);  // the acquisition wants new points: it fills the bound
  CHECK(CheckStimuli(*store, o.min_distance) == 7);
  // The new stimuli sit where the model is unsure: on average worth far more than the sweep.
  auto faces = store->ListFaces();
  REQUIRE(faces);
  double sweep_sum = 0.0, adaptive_sum = 0.0;
  int sweep_n = 0, adaptive_n = 0;
  for (const auto& f : *faces) {
    auto p = SurveyModel().Perceive(f.face.features.data());
    REQUIRE(p);
    const double a = AcquisitionValue(p->quality, SurveyModel().boundaries(), o.rule);
    if (storage::IsAdaptiveLabel(f.face.label)) {
      adaptive_sum += a;
      ++adaptive_n;
    } else {
      sweep_sum += a;
      ++sweep_n;
    }
  }
  REQUIRE(adaptive_n == 7);
  CHECK(adaptive_sum / adaptive_n > 2.0 * sweep_sum / sweep_n);
}

// Measured on the simulator (adaptive_survey.h): creating every stimulus under the first
// model put them all where that early model was unsure, and the served smiles lost variety.
TEST_CASE("adaptive survey: new stimuli are paced per model version", "[adaptive]") {
  SweepStore store;
  AdaptiveSurveyOptions o;
  o.max_faces = 64;
  o.faces_per_model = 5;
  const auto created_under = [&](const Model& model) {
    int created = 0;
    for (int p = 0; p < 12; ++p) {
      auto picks = AdaptiveSurveyNext(*store, &model, o, fmt::format("p-{}", p), 6);
      REQUIRE(picks);
      for (const auto& pick : *picks) {
        if (pick.kind != SurveyPickKind::kCreated) continue;
        ++created;
        CHECK(pick.face.face.label == fmt::format("adaptive (model v{})", model.version()));
      }
    }
    return created;
  };
  CHECK(created_under(SurveyModel()) == 5);  // the acquisition wants more: the pace stops it
  // The next model version may create as many again.
  ModelDocument doc = SurveyModel().document();
  doc.version += 1;
  auto next = Model::Create(std::move(doc));
  REQUIRE(next);
  CHECK(created_under(**next) == 5);
  CHECK(CheckStimuli(*store, o.min_distance) == 10);
}

TEST_CASE("adaptive survey: deterministic per model version, participant and count", "[adaptive]") {
  AdaptiveSurveyOptions o;
  SweepStore a, b;
  const auto first = Next(*a, o, "p-det", 8);
  const auto replay = Next(*a, o, "p-det", 8);  // the faces it created are found again
  const auto other = Next(*b, o, "p-det", 8);   // a second store with the same data
  REQUIRE(first.size() == 8);
  CHECK(Ids(replay) == Ids(first));
  CHECK(Ids(other) == Ids(first));
  for (std::size_t i = 0; i < first.size(); ++i) {
    CHECK(other[i].face.face.features == first[i].face.face.features);
  }
  CHECK(Ids(Next(*a, o, "p-det", 1)) == std::vector<std::string>{first[0].face.face.id});
  // After a rating (the request count moves) the participant is asked about something else.
  Rate(*a, "p-det", first[0].face.face.id);
  const auto after = Next(*a, o, "p-det", 1);
  REQUIRE(after.size() == 1);
  CHECK(after[0].face.face.id != first[0].face.face.id);
}

TEST_CASE("adaptive survey: a participant never gets a face twice", "[adaptive]") {
  SweepStore store;
  AdaptiveSurveyOptions o;
  o.max_faces = 20;
  o.faces_per_model = 20;
  std::set<std::string> rated;
  for (int i = 0; i < 84; ++i) {  // 64 sweep faces + 20 adaptive: every face once
    const auto picks = Next(*store, o, "p-once", 3);
    REQUIRE_FALSE(picks.empty());
    std::set<std::string> distinct;
    for (const auto& p : picks) {
      CHECK(rated.count(p.face.face.id) == 0);
      distinct.insert(p.face.face.id);
    }
    CHECK(distinct.size() == picks.size());
    rated.insert(picks[0].face.face.id);
    Rate(*store, "p-once", picks[0].face.face.id, 1 + i % 7);
  }
  CHECK(Next(*store, o, "p-once", 3).empty());  // all 84 rated, the bound reached
  CHECK(CheckStimuli(*store, o.min_distance) == 20);
}

TEST_CASE("adaptive survey: 8 concurrent threads create no duplicate stimuli", "[adaptive]") {
  SweepStore store;
  AdaptiveSurveyOptions o;
  o.max_faces = 24;
  o.faces_per_model = 10;  // the tighter bound, checked in the store's transaction too
  SurveyModel();           // trained before the threads start
  std::vector<std::thread> threads;
  std::vector<std::vector<SurveyPick>> got(8);
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&, t] {
      // Half the threads ask for the same participant (the same spots), half for their own.
      for (int r = 0; r < 4; ++r) {
        const std::string p = t % 2 == 0 ? "p-shared" : fmt::format("p-{}-{}", t, r);
        auto picks = AdaptiveSurveyNext(*store, &SurveyModel(), o, p, 5);
        if (picks) got[t].insert(got[t].end(), picks->begin(), picks->end());
      }
    });
  }
  for (auto& th : threads) th.join();
  for (const auto& g : got) CHECK(g.size() == 20);
  const std::int64_t adaptive = CheckStimuli(*store, o.min_distance);
  CHECK(adaptive <= o.faces_per_model);
  CHECK(adaptive > 0);
  // Every created pick names a distinct face.
  std::set<std::string> created;
  for (const auto& g : got) {
    for (const auto& p : g) {
      if (p.kind == SurveyPickKind::kCreated) CHECK(created.insert(p.face.face.id).second);
    }
  }
}

TEST_CASE("adaptive survey: without a perception model it is the sweep order", "[adaptive]") {
  SweepStore store;
  Rate(*store, "p-x", "f010");
  Rate(*store, "p-y", "f003");
  auto want = store->SurveyNextFaces("p-x", 50);
  REQUIRE(want);
  auto got = AdaptiveSurveyNext(*store, nullptr, AdaptiveSurveyOptions{}, "p-x", 50);
  REQUIRE(got);
  REQUIRE(got->size() == want->size());
  for (std::size_t i = 0; i < want->size(); ++i) {
    CHECK((*got)[i].face.face.id == (*want)[i].face.id);
    CHECK((*got)[i].kind == SurveyPickKind::kSweep);
  }
}

TEST_CASE("adaptive survey: share 1 is the sweep order, bound 0 creates nothing", "[adaptive]") {
  SweepStore store;
  AdaptiveSurveyOptions o;
  o.sweep_share = 1.0;
  auto want = store->SurveyNextFaces("p-s", 30);
  REQUIRE(want);
  const auto got = Next(*store, o, "p-s", 30);
  REQUIRE(got.size() == want->size());
  for (std::size_t i = 0; i < got.size(); ++i) CHECK(got[i].face.face.id == (*want)[i].face.id);
  o.sweep_share = 0.0;
  o.max_faces = 0;
  for (const auto& p : Next(*store, o, "p-s", 30)) CHECK(p.kind != SurveyPickKind::kCreated);
  CHECK(CheckStimuli(*store, o.min_distance) == 0);
}

TEST_CASE("adaptive survey: a holder's own unrated faces come first, whatever others rated",
          "[adaptive]") {
  // Regression (issue 15 probe): the sweep offered a lease holder its own unrated faces
  // first (Store::SurveyNextFor with `first`), the adaptive policy did not, so a tablet
  // asking again was handed other faces once other participants' ratings changed the values.
  SweepStore store;
  AdaptiveSurveyOptions o;
  const auto first = Next(*store, o, "p-mine", 6);
  REQUIRE(first.size() == 6);
  for (int k = 0; k < 3; ++k) {
    for (const auto& p : first) Rate(*store, fmt::format("p-other-{}", k), p.face.face.id);
  }
  // Without its holdings the participant is now asked about other faces (the rated ones
  // are no longer least rated, and a(x)/(n+1) fell for each).
  REQUIRE(Ids(Next(*store, o, "p-mine", 6)) != Ids(first));
  SurveyHandouts::Held held;
  held.mine = Ids(first);
  auto again = AdaptiveSurveyNext(*store, &SurveyModel(), o, "p-mine", 6, held);
  REQUIRE(again);
  CHECK(Ids(*again) == Ids(first));
  for (std::size_t i = 0; i < first.size(); ++i) {
    INFO("pick " << i);
    // The same kind of pick (a face created then is an existing one now).
    CHECK(((*again)[i].kind == SurveyPickKind::kSweep) ==
          (first[i].kind == SurveyPickKind::kSweep));
  }
  auto replay = AdaptiveSurveyNext(*store, &SurveyModel(), o, "p-mine", 6, held);
  REQUIRE(replay);
  CHECK(Ids(*replay) == Ids(first));  // deterministic with what it holds
  // A face of its own it has rated is not offered again, nor one held by another holder;
  // the rest of its faces still lead, in their order.
  Rate(*store, "p-mine", first[0].face.face.id);
  held.elsewhere = {first[2].face.face.id};
  auto later = AdaptiveSurveyNext(*store, &SurveyModel(), o, "p-mine", 6, held);
  REQUIRE(later);
  REQUIRE(later->size() == 6);
  const std::vector<std::string> lead = {first[1].face.face.id, first[3].face.face.id,
                                         first[4].face.face.id, first[5].face.face.id};
  const auto later_ids = Ids(*later);
  CHECK(std::vector<std::string>(later_ids.begin(), later_ids.begin() + 4) == lead);
  for (std::size_t i = 4; i < later->size(); ++i) {
    const std::string& id = (*later)[i].face.face.id;
    CHECK(id != first[0].face.face.id);
    CHECK(id != first[2].face.face.id);
  }
}
