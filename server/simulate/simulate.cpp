#include "server/simulate/simulate.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <ctime>
#include <numbers>
#include <set>
#include <utility>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "smiled/random.h"

namespace smiled::server::simulate {

namespace {

constexpr std::array<double, 4> kAngles = {-8.0, 0.0, 8.0, 16.0};
constexpr std::array<double, 4> kExtensions = {0.34, 0.40, 0.46, 0.52};
constexpr std::array<double, 4> kDentals = {0.00, 0.08, 0.16, 0.24};
constexpr std::size_t kFaces = 64;

// Random streams, one per purpose (so changing one part does not shift the others).
enum Stream : std::uint64_t {
  kRaterStream = 1,
  kAssignmentStream = 2,
  kAnswerStream = 3,
  kIdStream = 4,
  kClockStream = 5,
};

constexpr std::array<const char*, 8> kIntents = {"happy",     "sad",       "angry",   "fearful",
                                                 "disgusted", "surprised", "neutral", "other"};

double Logistic(double x) { return 1.0 / (1.0 + std::exp(-x)); }

// Unnormalised intent weights, in kIntents order, for perceived happiness p.
std::array<double, 8> IntentWeights(double p, double dental_show) {
  const double teeth = std::clamp(dental_show / 0.24, 0.0, 1.0);
  return {
      0.90 * Logistic((p - 4.3) / 0.6),                         // happy
      0.45 * Logistic((2.6 - p) / 0.6),                         // sad
      0.15 * Logistic((2.0 - p) / 0.5),                         // angry
      0.03 + 0.12 * teeth * Logistic((3.2 - p) / 0.7),          // fearful: teeth, no smile
      0.15 * Logistic((2.3 - p) / 0.5),                         // disgusted
      0.03 + 0.08 * teeth,                                      // surprised
      0.55 * std::exp(-((p - 3.5) / 1.1) * ((p - 3.5) / 1.1)),  // neutral
      0.04,                                                     // other
  };
}

const char* DrawIntent(Rng& rng, double p, double dental_show) {
  const auto w = IntentWeights(p, dental_show);
  double total = 0.0;
  for (double x : w) total += x;
  double u = Uniform01(rng) * total;
  for (std::size_t i = 0; i < w.size(); ++i) {
    if (u < w[i]) return kIntents[i];
    u -= w[i];
  }
  return kIntents.back();
}

std::string Uuid4(Rng& rng) {
  std::uint64_t hi = rng();
  std::uint64_t lo = rng();
  hi = (hi & 0xffffffffffff0fffULL) | 0x0000000000004000ULL;  // version 4
  lo = (lo & 0x3fffffffffffffffULL) | 0x8000000000000000ULL;  // variant 10
  return fmt::format("{:08x}-{:04x}-{:04x}-{:04x}-{:012x}", hi >> 32, (hi >> 16) & 0xffff,
                     hi & 0xffff, lo >> 48, lo & 0xffffffffffffULL);
}

// The features in smiled::kFeatureNames order (an ordered document, for readers' eyes).
nlohmann::ordered_json FeaturesJson(const FeatureVector& f) {
  nlohmann::ordered_json j;
  for (int k = 0; k < kNumFeatures; ++k) {
    j[std::string(smiled::kFeatureNames[static_cast<std::size_t>(k)])] = f[k];
  }
  return j;
}

nlohmann::ordered_json ResponseJson(const storage::Response& r) {
  nlohmann::ordered_json j;
  j["id"] = r.id;
  j["face_id"] = r.face_id;
  j["participant_id"] = r.participant_id;
  j["quality"] = r.quality;
  j["intent"] = r.intent;
  j["created_at"] = r.created_at;
  if (r.shown_ms) j["shown_ms"] = *r.shown_ms;
  return j;
}

}  // namespace

// Standard normal by Box–Muller from two Uniform01 draws (no std:: distributions).
double StandardNormal(Rng& rng) {
  const double u1 = 1.0 - Uniform01(rng);  // (0, 1]
  const double u2 = Uniform01(rng);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

std::int64_t SimulatedQuality(double h, double bias, double scale, double noise_sd, Rng& rng) {
  const double perceived = h + bias + scale * noise_sd * StandardNormal(rng);
  return std::clamp<std::int64_t>(std::lround(perceived), 1, 7);
}

Status SimulationOptions::Validate() const {
  if (participants < 1) {
    return Status::InvalidArgument("participants must be >= 1", "participants");
  }
  if (responses < 1 || responses > participants * static_cast<std::int64_t>(kFaces)) {
    return Status::InvalidArgument(fmt::format("responses must be in 1..participants*64 = {}",
                                               participants * static_cast<std::int64_t>(kFaces)),
                                   "responses");
  }
  if (polarizing_faces < 0 || polarizing_faces > static_cast<std::int64_t>(kFaces)) {
    return Status::InvalidArgument("polarizing_faces must be in 0..64", "polarizing_faces");
  }
  if (!std::isfinite(rater_bias_sd) || rater_bias_sd < 0) {
    return Status::InvalidArgument("rater_bias_sd must be finite and >= 0", "rater_bias_sd");
  }
  if (!std::isfinite(noise_sd) || noise_sd < 0) {
    return Status::InvalidArgument("noise_sd must be finite and >= 0", "noise_sd");
  }
  return Status::Ok();
}

std::vector<storage::Face> DefaultStimulusSweep() {
  std::vector<storage::Face> faces;
  faces.reserve(kFaces);
  for (std::size_t a = 0; a < kAngles.size(); ++a) {
    for (std::size_t e = 0; e < kExtensions.size(); ++e) {
      for (std::size_t d = 0; d < kDentals.size(); ++d) {
        storage::Face f;
        f.id = fmt::format("f{:03}", faces.size());
        f.label = fmt::format("sweep {}-{}-{} (simulated)", a + 1, e + 1, d + 1);
        f.features = FeatureVector(kAngles[a], kExtensions[e], kDentals[d]);
        faces.push_back(std::move(f));
      }
    }
  }
  return faces;
}

double PerceivedHappiness(const FeatureVector& f) {
  const double a = (f[kLipCornerAngle] - 18.0) / 26.0;
  const double e = (f[kLipCornerExtension] - 0.48) / 0.18;
  const double d = (f[kDentalShow] - 0.10) / 0.16;
  const double rise_angle = 1.0 - a * a;
  const double rise_extension = 1.0 - e * e;
  const double teeth = 1.0 - d * d;
  const double h = 1.4 + 2.6 * rise_angle + 1.2 * rise_extension + 0.9 * teeth +
                   0.6 * std::max(rise_angle, 0.0) * std::max(rise_extension, 0.0);
  return std::clamp(h, 1.0, 7.0);
}

double ExpectedRating(const FeatureVector& features, const SimulationOptions& o) {
  const double h = PerceivedHappiness(features);
  const auto phi = [](double z) { return 0.5 * std::erfc(-z / std::sqrt(2.0)); };
  constexpr int kNodes = 64;
  double total = 0.0;
  for (int i = 0; i < kNodes; ++i) {
    const double scale = 0.7 + 0.6 * (i + 0.5) / kNodes;  // s ~ U(0.7, 1.3)
    const double sd = std::hypot(o.rater_bias_sd, scale * o.noise_sd);
    // E[clamp(round(p), 1, 7)] = 1 + Σ_{k=1..6} P(p ≥ k + 0.5) (round half away from zero;
    // ties have probability 0).
    double e = 1.0;
    for (int k = 1; k <= 6; ++k) {
      e += sd > 0 ? 1.0 - phi((k + 0.5 - h) / sd) : (h >= k + 0.5 ? 1.0 : 0.0);
    }
    total += e;
  }
  return total / kNodes;
}

Result<SimulatedSurvey> Simulate(const SimulationOptions& o) {
  if (Status st = o.Validate(); !st.ok()) return Unexpected(st);
  SimulatedSurvey out;
  out.faces = DefaultStimulusSweep();
  for (const auto& f : out.faces) out.happiness.push_back(PerceivedHappiness(f.features));

  // The polarizing faces: h closest to 4 (mid-scale, so clamping does not hide the spread).
  std::vector<std::size_t> by_mid(kFaces);
  for (std::size_t i = 0; i < kFaces; ++i) by_mid[i] = i;
  std::stable_sort(by_mid.begin(), by_mid.end(), [&](std::size_t x, std::size_t y) {
    return std::abs(out.happiness[x] - 4.0) < std::abs(out.happiness[y] - 4.0);
  });
  std::vector<bool> polarizing(kFaces, false);
  for (std::int64_t i = 0; i < o.polarizing_faces; ++i) {
    polarizing[by_mid[static_cast<std::size_t>(i)]] = true;
    out.polarizing.push_back(out.faces[by_mid[static_cast<std::size_t>(i)]].id);
  }
  std::sort(out.polarizing.begin(), out.polarizing.end());

  const auto participants = static_cast<std::size_t>(o.participants);
  // Raters: bias, noise scale and how many faces each rates (8..14, then adjusted so the
  // total is exactly o.responses while staying in 0..64: with fewer responses than
  // participants some rate nothing).
  Rng rater_rng = MakeRng(o.seed, kRaterStream);
  std::vector<double> bias(participants), scale(participants);
  std::vector<std::int64_t> count(participants);
  std::int64_t total = 0;
  for (std::size_t i = 0; i < participants; ++i) {
    bias[i] = o.rater_bias_sd * StandardNormal(rater_rng);
    scale[i] = UniformReal(rater_rng, 0.7, 1.3);
    count[i] = 8 + static_cast<std::int64_t>(UniformIndex(rater_rng, 7));
    total += count[i];
  }
  while (total != o.responses) {
    const std::size_t i = UniformIndex(rater_rng, participants);
    if (total < o.responses && count[i] < static_cast<std::int64_t>(kFaces)) {
      ++count[i];
      ++total;
    } else if (total > o.responses && count[i] > 0) {
      --count[i];
      --total;
    }
  }

  Rng assign_rng = MakeRng(o.seed, kAssignmentStream);
  Rng answer_rng = MakeRng(o.seed, kAnswerStream);
  Rng id_rng = MakeRng(o.seed, kIdStream);
  Rng clock_rng = MakeRng(o.seed, kClockStream);
  std::vector<std::int64_t> rated(kFaces, 0);
  std::vector<std::size_t> order(kFaces);
  out.responses.reserve(static_cast<std::size_t>(o.responses));
  for (std::size_t p = 0; p < participants; ++p) {
    // Least-rated first, random among ties: a random permutation, stably sorted by count.
    for (std::size_t i = 0; i < kFaces; ++i) order[i] = i;
    for (std::size_t i = kFaces - 1; i > 0; --i) {
      std::swap(order[i], order[UniformIndex(assign_rng, i + 1)]);
    }
    std::stable_sort(order.begin(), order.end(),
                     [&](std::size_t x, std::size_t y) { return rated[x] < rated[y]; });
    std::int64_t t = o.start_unix_seconds + static_cast<std::int64_t>(p) * 300 +
                     static_cast<std::int64_t>(UniformIndex(clock_rng, 240));
    const std::string participant = fmt::format("sim-p{:04}", p + 1);
    for (std::int64_t k = 0; k < count[p]; ++k) {
      const std::size_t f = order[static_cast<std::size_t>(k)];
      ++rated[f];
      t += 15 + static_cast<std::int64_t>(UniformIndex(clock_rng, 31));
      double perceived = out.happiness[f] + bias[p];
      if (polarizing[f]) perceived += (Uniform01(answer_rng) < 0.5 ? -2.0 : 2.0);
      perceived += scale[p] * o.noise_sd * StandardNormal(answer_rng);
      storage::Response r;
      r.id = Uuid4(id_rng);
      r.face_id = out.faces[f].id;
      r.participant_id = participant;
      r.quality = std::clamp<std::int64_t>(std::lround(perceived), 1, 7);
      r.intent = DrawIntent(answer_rng, perceived, out.faces[f].features[kDentalShow]);
      r.created_at = storage::FormatRfc3339Seconds(t);
      out.responses.push_back(std::move(r));
    }
  }
  return out;
}

std::string RenderSurveyJson(const SimulatedSurvey& survey, std::uint64_t seed, int indent) {
  nlohmann::ordered_json doc;
  doc["simulated"] = true;
  doc["description"] =
      "SIMULATED survey data generated by `smiled simulate` (not real ratings): the default "
      "4x4x4 stimulus sweep rated by simulated participants (see server/simulate/simulate.h "
      "for the perception model). Each face minus its id is a PUT /v1/faces/{id} body; "
      "{\"responses\": [...]} is a POST /v1/responses body.";
  doc["seed"] = seed;
  doc["polarizing_faces"] = survey.polarizing;
  auto& faces = doc["faces"] = nlohmann::ordered_json::array();
  for (const auto& f : survey.faces) {
    nlohmann::ordered_json j;
    j["id"] = f.id;
    j["label"] = f.label;
    j["features"] = FeaturesJson(f.features);
    faces.push_back(std::move(j));
  }
  auto& responses = doc["responses"] = nlohmann::ordered_json::array();
  for (const auto& r : survey.responses) responses.push_back(ResponseJson(r));
  return doc.dump(indent);
}

std::string RenderFaceBody(const storage::Face& face) {
  nlohmann::ordered_json j;
  j["features"] = FeaturesJson(face.features);
  j["label"] = face.label;
  return j.dump();
}

std::string RenderResponsesBody(std::span<const storage::Response> responses) {
  nlohmann::ordered_json j;
  auto& arr = j["responses"] = nlohmann::ordered_json::array();
  for (const auto& r : responses) arr.push_back(ResponseJson(r));
  return j.dump();
}

Result<SeedReport> SeedIfEmpty(storage::Store& store, const SimulatedSurvey& survey) {
  SeedReport report;
  auto counts = store.GetCounts();
  if (!counts) return Unexpected(counts.error());
  if (counts->responses > 0) {
    report.reason =
        fmt::format("the database already holds {} responses; not seeding", counts->responses);
    return report;
  }
  if (counts->faces > 0) {
    auto faces = store.ListFaces();
    if (!faces) return Unexpected(faces.error());
    std::set<std::string> simulated;
    for (const auto& f : survey.faces) simulated.insert(f.id);
    for (const auto& f : *faces) {
      if (!simulated.contains(f.face.id)) {
        report.reason = fmt::format(
            "the database holds face '{}' that is not part of the simulation; not seeding",
            f.face.id);
        return report;
      }
    }
  }
  auto upserted = store.UpsertFaces(survey.faces);
  if (!upserted) return Unexpected(upserted.error());
  auto inserted = store.InsertResponses(survey.responses);
  if (!inserted) return Unexpected(inserted.error());
  report.seeded = true;
  report.faces = upserted->created + upserted->updated;
  report.accepted = inserted->accepted;
  report.duplicates = inserted->duplicates;
  return report;
}

Result<SweepReport> SeedSweep(storage::Store& store) {
  auto stored = store.ListFaces();
  if (!stored) return Unexpected(stored.error());
  std::set<std::string> present;
  for (const auto& f : *stored) present.insert(f.face.id);
  SweepReport report;
  std::vector<storage::Face> missing;
  for (storage::Face f : DefaultStimulusSweep()) {
    if (present.contains(f.id)) {
      ++report.kept;
      continue;
    }
    if (const auto cut = f.label.find(" (simulated)"); cut != std::string::npos) {
      f.label.erase(cut);
    }
    missing.push_back(std::move(f));
  }
  if (!missing.empty()) {
    auto upserted = store.UpsertFaces(std::move(missing));
    if (!upserted) return Unexpected(upserted.error());
    report.created = static_cast<int>(upserted->created);
  }
  return report;
}

}  // namespace smiled::server::simulate
