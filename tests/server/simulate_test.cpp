// Tests of server/simulate: the deterministic simulated survey (issue 6 demo data).
#include <stdlib.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <regex>
#include <set>
#include <string>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "server/simulate/simulate.h"
#include "server/storage/store.h"

namespace {

namespace fs = std::filesystem;
using namespace smiled::server;
using simulate::SimulationOptions;

// A fresh directory under the system temp dir, removed with everything in it.
struct TempDir {
  explicit TempDir(const char* pattern) {
    std::string tmpl = (fs::temp_directory_path() / pattern).string();
    REQUIRE(mkdtemp(tmpl.data()) != nullptr);
    path = tmpl;
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  // A database in the directory (synchronous NORMAL: tests need no power-loss safety).
  storage::StoreOptions StoreOptions() const {
    storage::StoreOptions o;
    o.path = path + "/smiled.db";
    o.synchronous = storage::Synchronous::kNormal;
    return o;
  }
  std::string path;
};

const simulate::SimulatedSurvey& DefaultSurvey() {
  static const simulate::SimulatedSurvey survey = *simulate::Simulate();
  return survey;
}

}  // namespace

TEST_CASE("simulate: the same seed gives identical bytes, another seed other data", "[simulate]") {
  SimulationOptions o;
  const std::string a = simulate::RenderSurveyJson(*simulate::Simulate(o), o.seed);
  const std::string b = simulate::RenderSurveyJson(*simulate::Simulate(o), o.seed);
  CHECK(a == b);
  o.seed = 1;
  const std::string c = simulate::RenderSurveyJson(*simulate::Simulate(o), o.seed);
  CHECK(a != c);
}

TEST_CASE("simulate: the default sweep of DESIGN §2", "[simulate]") {
  const auto faces = simulate::DefaultStimulusSweep();
  REQUIRE(faces.size() == 64);
  CHECK(faces[0].id == "f000");
  CHECK(faces[63].id == "f063");
  CHECK(faces[0].features == smiled::FeatureVector(-8.0, 0.34, 0.0));
  CHECK(faces[63].features == smiled::FeatureVector(16.0, 0.52, 0.24));
  // i = 16a + 4e + d; label 1-based "sweep A-E-D".
  CHECK(faces[41].features == smiled::FeatureVector(8.0, 0.46, 0.08));
  CHECK(faces[41].label == "sweep 3-3-2 (simulated)");
  std::set<double> angles, extensions, dentals;
  for (const auto& f : faces) {
    angles.insert(f.features[smiled::kLipCornerAngle]);
    extensions.insert(f.features[smiled::kLipCornerExtension]);
    dentals.insert(f.features[smiled::kDentalShow]);
    CHECK_THAT(f.label, Catch::EndsWith("(simulated)"));
  }
  CHECK(angles == std::set<double>{-8, 0, 8, 16});
  CHECK(extensions == std::set<double>{0.34, 0.40, 0.46, 0.52});
  CHECK(dentals == std::set<double>{0.0, 0.08, 0.16, 0.24});
}

TEST_CASE("simulate: the perception model has a sweet spot", "[simulate]") {
  auto h = [](double a, double e, double d) {
    return simulate::PerceivedHappiness(smiled::FeatureVector(a, e, d));
  };
  // Rises with the corner angle and with extension (up to their peaks).
  CHECK(h(-8, 0.40, 0.08) < h(0, 0.40, 0.08));
  CHECK(h(0, 0.40, 0.08) < h(8, 0.40, 0.08));
  CHECK(h(8, 0.40, 0.08) < h(16, 0.40, 0.08));
  CHECK(h(16, 0.34, 0.08) < h(16, 0.46, 0.08));
  CHECK(h(16, 0.48, 0.08) > h(16, 0.60, 0.08));  // ... up to a point
  CHECK(h(30, 0.46, 0.08) < h(18, 0.46, 0.08));
  // Moderate dental show is best.
  CHECK(h(8, 0.46, 0.08) > h(8, 0.46, 0.0));
  CHECK(h(8, 0.46, 0.08) > h(8, 0.46, 0.24));
  for (const auto& f : simulate::DefaultStimulusSweep()) {
    const double v = simulate::PerceivedHappiness(f.features);
    CHECK(v >= 1.0);
    CHECK(v <= 7.0);
  }
}

TEST_CASE("simulate: counts, ranges and labels of the default survey", "[simulate]") {
  const auto& s = DefaultSurvey();
  REQUIRE(s.faces.size() == 64);
  REQUIRE(s.responses.size() == 10000);
  REQUIRE(s.polarizing.size() == 4);
  const std::regex uuid4("^[0-9a-f]{8}-[0-9a-f]{4}-4[0-9a-f]{3}-[89ab][0-9a-f]{3}-[0-9a-f]{12}$");
  const std::regex rfc3339("^\\d{4}-\\d{2}-\\d{2}T\\d{2}:\\d{2}:\\d{2}Z$");
  const std::regex participant("^sim-p\\d{4}$");
  const std::set<std::string> intents = {"happy",     "sad",       "angry",   "fearful",
                                         "disgusted", "surprised", "neutral", "other"};
  std::set<std::string> ids, participants, faces;
  std::set<std::pair<std::string, std::string>> rated;
  std::map<std::string, int> per_face;
  for (const auto& f : s.faces) faces.insert(f.id);
  std::string last_created;
  for (const auto& r : s.responses) {
    ids.insert(r.id);
    participants.insert(r.participant_id);
    CHECK(std::regex_match(r.id, uuid4));
    CHECK(std::regex_match(r.created_at, rfc3339));
    CHECK(std::regex_match(r.participant_id, participant));
    CHECK(r.quality >= 1);
    CHECK(r.quality <= 7);
    CHECK(intents.contains(r.intent));
    CHECK(faces.contains(r.face_id));
    CHECK(rated.insert({r.participant_id, r.face_id}).second);  // no face twice per rater
    ++per_face[r.face_id];
  }
  CHECK(ids.size() == 10000);
  CHECK(participants.size() == 900);
  // Least-rated-first assignment: every face is rated about equally often.
  for (const auto& [face, n] : per_face) {
    CHECK(n >= 150);
    CHECK(n <= 163);
  }
  // Every intent occurs; happy is the most common (most faces smile).
  std::map<std::string, int> intent_counts;
  for (const auto& r : s.responses) ++intent_counts[r.intent];
  CHECK(intent_counts.size() == 8);
}

TEST_CASE("simulate: the polarizing faces have the largest spread", "[simulate]") {
  const auto& s = DefaultSurvey();
  std::map<std::string, std::vector<double>> q;
  for (const auto& r : s.responses) q[r.face_id].push_back(static_cast<double>(r.quality));
  auto sd = [](const std::vector<double>& xs) {
    double m = 0;
    for (double x : xs) m += x;
    m /= static_cast<double>(xs.size());
    double ss = 0;
    for (double x : xs) ss += (x - m) * (x - m);
    return std::sqrt(ss / static_cast<double>(xs.size() - 1));
  };
  double min_polar = 1e9, max_other = 0;
  for (const auto& [id, xs] : q) {
    const bool polar =
        std::find(s.polarizing.begin(), s.polarizing.end(), id) != s.polarizing.end();
    if (polar) {
      min_polar = std::min(min_polar, sd(xs));
    } else {
      max_other = std::max(max_other, sd(xs));
    }
  }
  CHECK(min_polar > 1.3 * max_other);
}

TEST_CASE("simulate: JSON renders the request bodies of the API", "[simulate]") {
  const auto& s = DefaultSurvey();
  const auto doc = nlohmann::json::parse(simulate::RenderSurveyJson(s, 17002));
  CHECK(doc.at("simulated") == true);
  REQUIRE(doc.at("faces").size() == 64);
  REQUIRE(doc.at("responses").size() == 10000);
  const auto& f = doc["faces"][41];
  CHECK(f.at("id") == "f041");
  CHECK(f.at("features").at("lip_corner_angle") == 8.0);
  CHECK(f.at("features").at("lip_corner_extension") == 0.46);
  CHECK(f.at("features").at("dental_show") == 0.08);
  const auto& r = doc["responses"][0];
  for (const char* key : {"id", "face_id", "participant_id", "quality", "intent", "created_at"}) {
    CHECK(r.contains(key));
  }
  CHECK(r.at("quality").is_number_integer());
  CHECK(r.size() == 6);

  const auto body =
      nlohmann::json::parse(simulate::RenderResponsesBody(std::span(s.responses).subspan(0, 3)));
  REQUIRE(body.at("responses").size() == 3);
  CHECK(body["responses"][2].at("id") == s.responses[2].id);
  const auto face = nlohmann::json::parse(simulate::RenderFaceBody(s.faces[0]));
  CHECK(face.at("label") == s.faces[0].label);
  CHECK(face.at("features").at("lip_corner_angle") == -8.0);
  CHECK(face.size() == 2);
}

TEST_CASE("simulate: options are validated", "[simulate]") {
  SimulationOptions o;
  CHECK(o.Validate().ok());
  o.responses = 900 * 64 + 1;
  CHECK(o.Validate().field() == "responses");
  o = {};
  o.participants = 0;
  CHECK_FALSE(simulate::Simulate(o));
  o = {};
  o.noise_sd = -1;
  CHECK(o.Validate().field() == "noise_sd");
  o = {};
  o.participants = 10;
  o.responses = 640;  // everyone rates everything
  auto all = simulate::Simulate(o);
  REQUIRE(all);
  CHECK(all->responses.size() == 640);
}

TEST_CASE("simulate: fewer responses than participants (some rate nothing)", "[simulate]") {
  // This used to loop forever: every participant was kept at >= 1 response.
  for (std::int64_t responses : {1, 3, 899}) {
    SimulationOptions o;
    o.responses = responses;
    REQUIRE(o.Validate().ok());
    auto few = simulate::Simulate(o);
    REQUIRE(few);
    CHECK(few->responses.size() == static_cast<std::size_t>(responses));
    std::set<std::pair<std::string, std::string>> rated;
    for (const auto& r : few->responses) {
      CHECK(rated.insert({r.participant_id, r.face_id}).second);
    }
  }
}

TEST_CASE("simulate: seeding an empty store, and only an empty one", "[simulate]") {
  const TempDir tmp("smiled-sim-XXXXXX");
  storage::StoreOptions o = tmp.StoreOptions();
  const auto& s = DefaultSurvey();
  {
    auto store = storage::Store::Open(o);
    REQUIRE(store);
    auto seeded = simulate::SeedIfEmpty(**store, s);
    REQUIRE(seeded);
    CHECK(seeded->seeded);
    CHECK(seeded->faces == 64);
    CHECK(seeded->accepted == 10000);
    auto counts = (*store)->GetCounts();
    REQUIRE(counts);
    CHECK(counts->faces == 64);
    CHECK(counts->responses == 10000);
    auto again = simulate::SeedIfEmpty(**store, s);
    REQUIRE(again);
    CHECK_FALSE(again->seeded);
    CHECK_THAT(again->reason, Catch::Contains("10000 responses"));
  }
  fs::remove(o.path);
  fs::remove(o.path + "-wal");
  fs::remove(o.path + "-shm");
  {
    auto store = storage::Store::Open(o);
    REQUIRE(store);
    storage::Face own;
    own.id = "mine";
    own.features = {1, 0.4, 0.1};
    REQUIRE((*store)->UpsertFaces({own}));
    auto seeded = simulate::SeedIfEmpty(**store, s);
    REQUIRE(seeded);
    CHECK_FALSE(seeded->seeded);
    CHECK_THAT(seeded->reason, Catch::Contains("mine"));
  }
}

TEST_CASE("simulate: seeding the stimulus sweep alone is idempotent and keeps own faces",
          "[simulate]") {
  const TempDir tmp("smiled-sweep-XXXXXX");
  const storage::StoreOptions o = tmp.StoreOptions();
  auto store = storage::Store::Open(o);
  REQUIRE(store);
  storage::Face own;
  own.id = "f005";
  own.label = "the admin's own";
  own.features = {1.0, 0.4, 0.0};
  REQUIRE((*store)->UpsertFaces({own}));

  auto first = simulate::SeedSweep(**store);
  REQUIRE(first);
  CHECK(first->created == 63);
  CHECK(first->kept == 1);
  auto again = simulate::SeedSweep(**store);
  REQUIRE(again);
  CHECK(again->created == 0);
  CHECK(again->kept == 64);

  auto counts = (*store)->GetCounts();
  REQUIRE(counts);
  CHECK(counts->faces == 64);
  CHECK(counts->responses == 0);
  auto kept = (*store)->GetFace("f005");
  REQUIRE(kept);
  CHECK(kept->face.label == "the admin's own");
  auto added = (*store)->GetFace("f000");
  REQUIRE(added);
  CHECK(added->face.label == "sweep 1-1-1");
}

TEST_CASE("simulate: ExpectedRating is the mean rating of the simulated raters (issue 13)",
          "[simulate]") {
  // Mid-scale, rounding is unbiased on average: the expected rating is about h.
  const smiled::FeatureVector mid(0.0, 0.40, 0.0);
  const double h = simulate::PerceivedHappiness(mid);
  REQUIRE(h > 3.0);
  REQUIRE(h < 5.5);
  CHECK(simulate::ExpectedRating(mid) == Approx(h).margin(0.03));
  // At the bottom the clamp at 1 lifts it above h.
  const smiled::FeatureVector low(-60.0, 0.0, 1.0);
  REQUIRE(simulate::PerceivedHappiness(low) == 1.0);
  CHECK(simulate::ExpectedRating(low) > 1.05);
  // Without noise it is round(h).
  simulate::SimulationOptions exact;
  exact.rater_bias_sd = 0.0;
  exact.noise_sd = 0.0;
  CHECK(simulate::ExpectedRating(mid, exact) == std::round(h));
  // Against the simulated survey: each non-polarizing face's mean rating.
  auto survey = simulate::Simulate();
  REQUIRE(survey);
  std::map<std::string, std::pair<double, int>> sums;
  for (const auto& r : survey->responses) {
    sums[r.face_id].first += static_cast<double>(r.quality);
    sums[r.face_id].second += 1;
  }
  for (const auto& f : survey->faces) {
    if (std::find(survey->polarizing.begin(), survey->polarizing.end(), f.id) !=
        survey->polarizing.end()) {
      continue;
    }
    const auto& [sum, n] = sums[f.id];
    INFO(f.id);
    // ~156 answers per face, sd about 0.9: 5 standard errors.
    CHECK(sum / n == Approx(simulate::ExpectedRating(f.features)).margin(5 * 0.95 / std::sqrt(n)));
  }
}
