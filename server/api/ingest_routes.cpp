// Faces, the survey and responses: PUT/GET /v1/faces..., GET /v1/survey/next,
// GET /v1/survey/config, POST /v1/responses (DESIGN §6, proto/openapi.json).
#include <algorithm>
#include <cctype>
#include <charconv>
#include <chrono>
#include <cmath>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "server/api/api.h"
#include "server/api/api_util.h"
#include "server/model/model_json.h"
#include "server/storage/rfc3339.h"
#include "server/survey/adaptive_survey.h"
#include "server/survey/survey_handouts.h"
#include "server/web/web_routes.h"

namespace smiled::server {
namespace {

using nlohmann::json;

constexpr std::size_t kBodyFace = 16 << 10;
// The most faces one GET /v1/survey/next?count= hands out (a tablet's offline queue).
constexpr int kMaxSurveyCount = 50;

bool IsFaceId(std::string_view id) {
  if (id.empty() || id.size() > 64) return false;
  return std::all_of(id.begin(), id.end(),
                     [](unsigned char c) { return std::isalnum(c) || c == '_' || c == '-'; });
}

// The participant id rule, also served by GET /v1/survey/config so that the survey page
// checks ids exactly as the server does (issue 18). The server does not trim: the page
// trims what is typed before checking it.
constexpr std::size_t kParticipantIdMaxLength = 128;
constexpr const char* kParticipantIdPattern = "^[A-Za-z0-9._:@-]{1,128}$";
constexpr const char* kParticipantIdMustMatch = "must match ^[A-Za-z0-9._:@-]{1,128}$";
constexpr const char* kTabletIdMustMatch =
    "must match ^[A-Za-z0-9._:@-]{1,128}$ (as a participant id)";
constexpr const char* kParticipantIdRule =
    "1 to 128 characters: letters A-Z and a-z, digits, '.', '_', ':', '@' or '-'";

bool IsParticipantId(std::string_view id) {
  if (id.empty() || id.size() > kParticipantIdMaxLength) return false;
  return std::all_of(id.begin(), id.end(), [](unsigned char c) {
    return std::isalnum(c) || c == '.' || c == '_' || c == ':' || c == '@' || c == '-';
  });
}

bool IsUuid(std::string_view s) {
  if (s.size() != 36) return false;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const bool dash = i == 8 || i == 13 || i == 18 || i == 23;
    if (dash ? s[i] != '-' : !std::isxdigit(static_cast<unsigned char>(s[i]))) return false;
  }
  return true;
}

// shown_ms: how long the face was shown before the rating (issue 18); at most a day.
constexpr std::int64_t kMaxShownMs = 86'400'000;

json NullableNumber(bool present, double v) { return present ? json(v) : json(nullptr); }

json FaceJson(const storage::FaceWithAggregate& f, const FaceState& state) {
  const auto& a = f.aggregate;
  json j = {{"id", f.face.id},
            {"label", f.face.label},
            {"features", FeaturesToJson(f.face.features.data())},
            {"n", a.n},
            {"mean", NullableNumber(a.n > 0, a.mean)},
            {"sd", NullableNumber(a.n > 1, a.sd())},
            {"se", NullableNumber(a.n > 1, a.se())},
            {"status", std::string(FaceStatusName(state.status))},
            {"bin", state.bin ? json(*state.bin) : json(nullptr)},
            {"created_at", f.face.created_at},
            {"updated_at", f.face.updated_at}};
  return j;
}

class IngestRoutes {
 public:
  // One survey/next request: who asks, from which tablet ("" none), for how many faces.
  struct Handout {
    std::string participant;
    std::string tablet;
    int count = 1;
  };

  explicit IngestRoutes(const ApiContext& c) : c_(c) {
    // The config was validated at start-up (--adaptive-rule among it).
    if (auto o = AdaptiveSurveyOptions::FromConfig(*c_.config)) adaptive_ = *o;
  }

  HttpResponse PutFace(const HttpRequest& req) const {
    const std::string& id = req.path_params.at(0);
    if (!IsFaceId(id)) {
      return ValidationProblem("invalid face id",
                               {{"path.id", "must match ^[A-Za-z0-9_-]{1,64}$"}});
    }
    if (Status s = CheckQuery(req, {}); !s.ok()) return ProblemFromStatus(s);
    auto body = ParseJsonObject(req);
    if (!body) return body.error();
    if (Status s = CheckFields(*body, "", {"features", "label"}); !s.ok()) {
      return ProblemFromStatus(s);
    }
    storage::Face face;
    face.id = id;
    if (Status s =
            FaceFeaturesFromJson(body->value("features", json()), "features", face.features.data());
        !s.ok()) {
      return ProblemFromStatus(s);
    }
    if (body->contains("label")) {
      const json& label = (*body)["label"];
      if (!label.is_string() || label.get<std::string>().size() > 256) {
        return ValidationProblem("invalid label", {{"label", "must be a string of at most 256"}});
      }
      face.label = label.get<std::string>();
    }
    auto existing = c_.store->GetFace(id);
    if (existing && existing->aggregate.n > 0 && !(existing->face.features == face.features)) {
      return Problem(409, "Conflict",
                     fmt::format("face {} already has {} ratings; its features cannot change "
                                 "(create a new face instead)",
                                 id, existing->aggregate.n),
                     {{"features", "differs from the rated face"}});
    }
    if (!existing && existing.error().code() != StatusCode::kNotFound) {
      return ProblemFromStatus(existing.error());
    }
    auto result = c_.store->UpsertFaces({face});
    if (!result) return ProblemFromStatus(result.error());
    c_.trainer->NotifyIngest();
    return FaceReply(result->created > 0 ? 201 : 200, id);
  }

  HttpResponse GetFace(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {}); !s.ok()) return ProblemFromStatus(s);
    return FaceReply(200, req.path_params.at(0));
  }

  HttpResponse FaceSvg(const HttpRequest& req) const {
    auto face = c_.store->GetFace(req.path_params.at(0));
    if (!face) return ProblemFromStatus(face.error());
    FaceSvgInput point;
    point.lip_corner_angle = face->face.features[kLipCornerAngle];
    point.lip_corner_extension = face->face.features[kLipCornerExtension];
    point.dental_show = face->face.features[kDentalShow];
    return FaceSvgResponse(req, point, "Face " + face->face.id);
  }

  HttpResponse ListFaces(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {"status"}); !s.ok()) return ProblemFromStatus(s);
    auto status = req.Query("status");
    if (status && *status != "pending" && *status != "excluded" && *status != "used") {
      return ValidationProblem("unknown status",
                               {{"query.status", "must be pending, excluded or used"}});
    }
    auto faces = c_.store->ListFaces();
    if (!faces) return ProblemFromStatus(faces.error());
    auto states = c_.trainer->FaceStates(*faces);
    if (!states) return ProblemFromStatus(states.error());
    json list = json::array();
    for (std::size_t i = 0; i < faces->size(); ++i) {
      const FaceState& s = (*states)[i];
      if (status && FaceStatusName(s.status) != *status) continue;
      list.push_back(FaceJson((*faces)[i], s));
    }
    return JsonReply(200, {{"faces", std::move(list)}});
  }

  // ?participant_id=&count=&tablet_id=: the next `count` faces (1..50, default 1) in the
  // store's order; "face" is the first of "faces". Each answer is a hand-out
  // (survey_handouts.h): its faces are leased to tablet_id (or to the participant's untagged
  // holder when absent) for --survey-lease seconds, and no other hand-out of the participant gets
  // them meanwhile; the same tablet_id asking again gets its faces again. Nothing left: 404
  // survey-complete, with "faces" (how many faces the server has: 0 means there is nothing
  // to rate yet). Nothing left but faces out with other hand-outs: 409 survey-handed-out with
  // Retry-After (the first lease's expiry).
  HttpResponse SurveyNext(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {"participant_id", "count", "tablet_id"}); !s.ok()) {
      return ProblemFromStatus(s);
    }
    auto participant = req.Query("participant_id");
    if (!participant) {
      return ValidationProblem("participant_id is required",
                               {{"query.participant_id", "is required"}});
    }
    if (!IsParticipantId(*participant)) {
      return ValidationProblem("invalid participant id",
                               {{"query.participant_id", kParticipantIdMustMatch}});
    }
    int count = 1;
    if (auto text = req.Query("count")) {
      const auto [end, ec] = std::from_chars(text->data(), text->data() + text->size(), count);
      if (text->empty() || ec != std::errc() || end != text->data() + text->size() || count < 1 ||
          count > kMaxSurveyCount) {
        return ValidationProblem(
            "invalid count",
            {{"query.count", fmt::format("must be an integer in [1, {}]", kMaxSurveyCount)}});
      }
    }
    std::string tablet;
    if (auto t = req.Query("tablet_id")) {
      if (!IsParticipantId(*t)) {
        return ValidationProblem("invalid tablet id",
                                 {{"query.tablet_id", std::string(kTabletIdMustMatch)}});
      }
      tablet = *t;
    }
    const Handout h{*participant, tablet, count};
    if (c_.config->survey_policy == "adaptive") {
      auto model = c_.models != nullptr ? c_.models->Current() : nullptr;
      if (model && model->perception() != nullptr) return AdaptiveNext(h, *model);
    }
    std::vector<storage::FaceWithAggregate> picked;
    std::int64_t remaining = 0;
    auto leased = HandOut(h, [&](const SurveyHandouts::Held& held) {
      // The holder's own unrated faces first (a retry gets the same faces), then the order.
      auto next = c_.store->SurveyNextFor(h.participant, h.count, held.mine, held.elsewhere);
      if (!next) return Result<std::vector<std::string>>(Unexpected(next.error()));
      picked = std::move(next->faces);
      remaining = next->remaining;
      std::vector<std::string> ids;
      for (const auto& f : picked) ids.push_back(f.face.id);
      return Result<std::vector<std::string>>(std::move(ids));
    });
    if (!leased) return ProblemFromStatus(leased.error());
    if (picked.empty()) return NothingFree(h);
    json faces = json::array();
    for (const auto& n : picked) {
      const auto& f = n.face;
      faces.push_back({{"id", f.id},
                       {"features", FeaturesToJson(f.features.data())},
                       {"svg", "/v1/faces/" + f.id + ".svg"}});
    }
    json face = faces.front();
    return JsonReply(200, {{"face", std::move(face)},
                           {"faces", std::move(faces)},
                           {"participant_id", *participant},
                           {"remaining", remaining}});
  }

  // survey/next of the adaptive policy (DESIGN §12, server/survey/adaptive_survey.h): the
  // same shape, each face with "label" and "pick" (sweep: the kept share; acquisition: chosen
  // by the perception model, an existing face or one created for it, so that a replayed
  // request answers byte for byte the same), and the model version that chose them.
  HttpResponse AdaptiveNext(const Handout& h, const Model& model) const {
    std::vector<SurveyPick> picked;
    std::int64_t remaining = 0;
    auto leased = HandOut(h, [&](const SurveyHandouts::Held& held) {
      auto next = AdaptiveSurveyNext(*c_.store, &model, adaptive_, h.participant, h.count, held,
                                     &remaining);
      if (!next) return Result<std::vector<std::string>>(Unexpected(next.error()));
      picked = std::move(*next);
      std::vector<std::string> ids;
      for (const auto& p : picked) ids.push_back(p.face.face.id);
      return Result<std::vector<std::string>>(std::move(ids));
    });
    if (!leased) return ProblemFromStatus(leased.error());
    if (picked.empty()) return NothingFree(h);
    json faces = json::array();
    for (const auto& n : picked) {
      const auto& f = n.face.face;
      faces.push_back({{"id", f.id},
                       {"features", FeaturesToJson(f.features.data())},
                       {"svg", "/v1/faces/" + f.id + ".svg"},
                       {"label", f.label},
                       {"pick", n.kind == SurveyPickKind::kSweep ? "sweep" : "acquisition"}});
    }
    json face = faces.front();
    return JsonReply(200, {{"face", std::move(face)},
                           {"faces", std::move(faces)},
                           {"participant_id", h.participant},
                           {"remaining", remaining},
                           {"policy", "adaptive"},
                           {"model_version", model.version()}});
  }

  // Runs `pick` as a hand-out of `h` (the participant's lock held, leases recorded).
  Result<std::vector<std::string>> HandOut(const Handout& h,
                                           const SurveyHandouts::Pick& pick) const {
    return handouts_->HandOut(h.participant, h.tablet,
                              std::chrono::duration<double>(c_.config->survey_lease_s), pick);
  }

  // Nothing to hand out: 409 survey-handed-out when faces are out with other hand-outs of
  // the participant (they come back when rated elsewhere or at the lease's expiry), else the
  // 404 of SurveyComplete.
  HttpResponse NothingFree(const Handout& h) const {
    auto wait = handouts_->SecondsToFirstExpiry(h.participant, h.tablet);
    if (!wait) return SurveyComplete(h.participant);
    const auto seconds = static_cast<std::int64_t>(std::ceil(std::max(*wait, 1.0)));
    HttpResponse r = Problem(
        409, "Faces handed out",
        fmt::format("every face participant {} has not rated is out with another hand-out (another "
                    "tablet or request); ask again in {} s, or when those ratings are sent",
                    h.participant, seconds),
        {{"query.participant_id", "every unrated face is handed out to another tablet"}},
        "urn:smiled:problem:survey-handed-out");
    r.headers.emplace_back("Retry-After", std::to_string(seconds));
    return r;
  }

  // The 404 of a participant with nothing left to rate; "faces": 0 on an empty server.
  HttpResponse SurveyComplete(const std::string& participant) const {
    auto counts = c_.store->GetCounts();
    if (!counts) return ProblemFromStatus(counts.error());
    const bool empty = counts->faces == 0;
    HttpResponse r = Problem(404, "Survey complete",
                             empty ? "there are no faces to rate yet"
                                   : "participant " + participant + " has rated every face",
                             {}, "urn:smiled:problem:survey-complete");
    json body = json::parse(r.body, nullptr, /*allow_exceptions=*/false);
    if (body.is_object()) {
      body["faces"] = counts->faces;
      r.body = body.dump();
    }
    return r;
  }

  HttpResponse SurveyConfig(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {}); !s.ok()) return ProblemFromStatus(s);
    return JsonReply(
        200, {{"quality", {{"min", c_.config->quality_min}, {"max", c_.config->quality_max}}},
              {"intents", c_.config->intents},
              {"participant_id_pattern", kParticipantIdPattern},
              {"participant_id",
               {{"pattern", kParticipantIdPattern},
                {"max_length", kParticipantIdMaxLength},
                {"rule", kParticipantIdRule}}}});
  }

  HttpResponse PostResponses(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {}); !s.ok()) return ProblemFromStatus(s);
    auto body = ParseJsonObject(req);
    if (!body) return body.error();
    if (Status s = CheckFields(*body, "", {"responses"}); !s.ok()) return ProblemFromStatus(s);
    auto it = body->find("responses");
    if (it == body->end() || !it->is_array()) {
      return ValidationProblem("responses must be an array",
                               {{"responses", "is required and must be an array"}});
    }
    if (it->empty()) {
      return ValidationProblem("the batch is empty", {{"responses", "must not be empty"}});
    }
    if (it->size() > c_.config->max_batch) {
      return ValidationProblem(
          fmt::format("a batch holds at most {} responses", c_.config->max_batch),
          {{"responses",
            fmt::format("has {} items; at most {}", it->size(), c_.config->max_batch)}});
    }
    std::vector<storage::Response> batch;
    std::vector<FieldError> errors;
    batch.reserve(it->size());
    for (std::size_t i = 0; i < it->size(); ++i) {
      auto r = ParseResponse((*it)[i], Index("responses", i), &errors);
      if (r) batch.push_back(std::move(*r));
    }
    // Unknown faces are listed with the other errors (the store checks again, atomically).
    if (Status s = AddUnknownFaces(*it, &errors); !s.ok()) return ProblemFromStatus(s);
    if (!errors.empty()) {
      // The count first: the order of evaluation of the arguments is unspecified.
      std::string detail = fmt::format("{} invalid field(s); nothing was stored", errors.size());
      return ValidationProblem(std::move(detail), std::move(errors));
    }
    return StoreBatch(std::move(batch));
  }

  // One batch item; nullopt (and its errors appended, each with its path) if invalid.
  std::optional<storage::Response> ParseResponse(const json& item, const std::string& at,
                                                 std::vector<FieldError>* errors) const {
    if (!item.is_object()) {
      errors->push_back({at, "must be an object"});
      return std::nullopt;
    }
    const std::size_t before = errors->size();
    static const char* kKnown[] = {"id",     "face_id",    "participant_id", "quality",
                                   "intent", "created_at", "shown_ms"};
    for (auto f = item.begin(); f != item.end(); ++f) {
      if (std::none_of(std::begin(kKnown), std::end(kKnown),
                       [&](const char* k) { return f.key() == k; })) {
        errors->push_back({Join(at, f.key()), "is not a known field"});
      }
    }
    auto text = [&](const char* name, auto check) -> std::string {
      auto v = item.find(name);
      if (v == item.end()) {
        errors->push_back({Join(at, name), "is required"});
      } else if (std::string why = check(*v); !why.empty()) {
        errors->push_back({Join(at, name), std::move(why)});
      } else {
        return v->get<std::string>();
      }
      return {};
    };
    auto rule = [](auto valid, const char* message) {
      return [valid, message](const json& v) -> std::string {
        return v.is_string() && valid(v.get<std::string>()) ? "" : message;
      };
    };
    storage::Response r;
    r.id = text("id", rule(IsUuid, "must be a UUID (8-4-4-4-12 hex digits)"));
    r.face_id = text("face_id", rule(IsFaceId, "must match ^[A-Za-z0-9_-]{1,64}$"));
    r.participant_id = text("participant_id", rule(IsParticipantId, kParticipantIdMustMatch));
    r.created_at = text("created_at", [](const json& v) -> std::string {
      if (!v.is_string()) return "must be an RFC 3339 date-time";
      auto t = storage::ParseRfc3339(v.get<std::string>());
      return t ? "" : "must be an RFC 3339 date-time that exists: " + t.error().message();
    });
    const auto& intents = c_.config->intents;
    r.intent =
        text("intent", rule(
                           [&](const std::string& s) {
                             return std::find(intents.begin(), intents.end(), s) != intents.end();
                           },
                           "must be one of the configured intents"));
    r.quality = Integer(item, at, "quality", c_.config->quality_min, c_.config->quality_max,
                        /*required=*/true, errors)
                    .value_or(0);
    r.shown_ms = Integer(item, at, "shown_ms", 0, kMaxShownMs, /*required=*/false, errors);
    if (errors->size() != before) return std::nullopt;
    return r;
  }

  // item[name] as an integer in [lo, hi]; nullopt when absent or invalid (then an error
  // naming at.name is appended, for a missing one only if required).
  static std::optional<std::int64_t> Integer(const json& item, const std::string& at,
                                             const char* name, std::int64_t lo, std::int64_t hi,
                                             bool required, std::vector<FieldError>* errors) {
    auto q = item.find(name);
    if (q == item.end()) {
      if (required) errors->push_back({Join(at, name), "is required"});
      return std::nullopt;
    }
    if (!q->is_number_integer() ||
        (q->is_number_unsigned() && q->get<std::uint64_t>() > static_cast<std::uint64_t>(hi)) ||
        q->get<std::int64_t>() < lo || q->get<std::int64_t>() > hi) {
      errors->push_back({Join(at, name), fmt::format("must be an integer in [{}, {}]", lo, hi)});
      return std::nullopt;
    }
    return q->get<std::int64_t>();
  }

  // Appends "responses[i].face_id: unknown face" for every item naming a face not stored.
  Status AddUnknownFaces(const json& items, std::vector<FieldError>* errors) const {
    std::vector<std::pair<std::size_t, std::string>> refs;  // (item, face_id)
    for (std::size_t i = 0; i < items.size(); ++i) {
      const json& item = items[i];
      if (!item.is_object()) continue;
      auto f = item.find("face_id");
      if (f == item.end() || !f->is_string() || !IsFaceId(f->get<std::string>())) continue;
      refs.emplace_back(i, f->get<std::string>());
    }
    std::vector<std::string> face_ids;
    face_ids.reserve(refs.size());
    for (const auto& ref : refs) face_ids.push_back(ref.second);
    auto missing = c_.store->MissingFaces(std::move(face_ids));
    if (!missing) return missing.error();
    const std::set<std::string> unknown(missing->begin(), missing->end());
    for (const auto& [i, face_id] : refs) {
      if (unknown.count(face_id) != 0) {
        errors->push_back(
            {Join(Index("responses", i), "face_id"), fmt::format("unknown face '{}'", face_id)});
      }
    }
    return Status::Ok();
  }

  // Stores a valid batch: 200 with the counts, 409 listing every conflicting id (the same
  // id twice in one batch with different content is a conflict too), or the store's error.
  HttpResponse StoreBatch(std::vector<storage::Response> batch) const {
    std::vector<std::pair<std::string, std::string>> rated;  // (participant, face)
    rated.reserve(batch.size());
    for (const auto& r : batch) rated.emplace_back(r.participant_id, r.face_id);
    std::vector<storage::ResponseConflict> conflicts;
    auto result = c_.store->InsertResponses(std::move(batch), &conflicts);
    if (!result) {
      const Status& s = result.error();
      if (s.code() == StatusCode::kAlreadyExists) {
        std::vector<FieldError> errors;
        std::size_t repeats = 0;
        for (const auto& c : conflicts) {
          if (!c.rated_by.empty()) {
            ++repeats;
            errors.push_back({Join(Index("responses", c.index), "face_id"),
                              c.earlier ? fmt::format("repeats the rating of responses[{}] of "
                                                      "this batch (same participant and face)",
                                                      *c.earlier)
                                        : fmt::format("the participant has already rated this "
                                                      "face (response '{}')",
                                                      c.rated_by)});
            continue;
          }
          errors.push_back(
              {Join(Index("responses", c.index), "id"),
               c.earlier ? fmt::format("response id '{}' repeats responses[{}] of this batch "
                                       "with different content ({} differ)",
                                       c.id, *c.earlier, c.differs)
                         : fmt::format("response id '{}' is already stored with different "
                                       "content ({} differ)",
                                       c.id, c.differs)});
        }
        if (errors.empty()) errors.push_back({s.field(), s.message()});
        std::string detail =
            repeats == errors.size()
                ? fmt::format(
                      "{} response(s) rate a face their participant has already rated "
                      "(one rating per participant and face); nothing was stored",
                      repeats)
                : fmt::format(
                      "{} response(s) conflict: a response id already stored (or "
                      "earlier in the batch) with different content, or a second rating "
                      "of a face by its participant; nothing was stored (a response id "
                      "can be used once, a face rated once per participant)",
                      errors.size());
        return Problem(
            409, "Conflict", std::move(detail), std::move(errors),
            repeats == errors.size() ? "urn:smiled:problem:already-rated" : "about:blank");
      }
      if (s.code() == StatusCode::kInvalidArgument) {
        return ValidationProblem(s.message() + "; nothing was stored", {{s.field(), s.message()}});
      }
      return ProblemFromStatus(s);
    }
    for (const auto& [participant, face] : rated) handouts_->Release(participant, face);
    if (result->accepted > 0) {
      accepted_->Inc(static_cast<double>(result->accepted));
      c_.trainer->NotifyIngest();
    }
    duplicates_->Inc(static_cast<double>(result->duplicates));
    batches_->Inc();
    return JsonReply(200, {{"accepted", result->accepted}, {"duplicates", result->duplicates}});
  }

  static void Register(HttpServer& server, const std::shared_ptr<IngestRoutes>& self) {
    self->RegisterOn(server, self);
  }

 private:
  void RegisterOn(HttpServer& server, const std::shared_ptr<IngestRoutes>& self) {
    const char* help = "Survey responses received, by result";
    accepted_ =
        &c_.metrics->GetCounter("smiled_ingest_responses_total", help, {{"result", "accepted"}});
    duplicates_ =
        &c_.metrics->GetCounter("smiled_ingest_responses_total", help, {{"result", "duplicate"}});
    batches_ = &c_.metrics->GetCounter("smiled_ingest_batches_total", "Accepted ingest batches");
    c_.metrics->SetGaugeCallback(
        "smiled_survey_leases", "Survey faces handed out and leased, not yet rated or expired", {},
        [handouts = handouts_] { return static_cast<double>(handouts->LiveLeases()); });
    auto route = [&](const char* method, const char* pattern, const char* name, Role role,
                     std::size_t body, HttpResponse (IngestRoutes::*fn)(const HttpRequest&) const) {
      server.Route(method, pattern, RouteOptions{role, body, name},
                   [self, fn](const HttpRequest& r) { return ((*self).*fn)(r); });
    };
    const std::size_t batch_bytes = std::min<std::size_t>(
        c_.config->max_body_bytes, 1024 + c_.config->max_batch * std::size_t{1024});
    route("PUT", R"(/v1/faces/([^/]+))", "/v1/faces/{id}", Role::kAdmin, kBodyFace,
          &IngestRoutes::PutFace);
    route("GET", R"(/v1/faces/([A-Za-z0-9_-]{1,64})\.svg)", "/v1/faces/{id}.svg", Role::kNone, 0,
          &IngestRoutes::FaceSvg);
    route("GET", R"(/v1/faces/([^/]+))", "/v1/faces/{id}", Role::kNone, 0, &IngestRoutes::GetFace);
    route("GET", R"(/v1/faces)", "/v1/faces", Role::kNone, 0, &IngestRoutes::ListFaces);
    // GET /v1/survey/next needs the ingest role (admin passes too) whenever tokens are
    // configured, as POST /v1/responses does; the open development mode (loopback, no
    // tokens) stays open like every route. Why: it is the tablet's call (DESIGN §6) and every
    // answer is a hand-out that leases faces (survey_handouts.h). Public, it let any client
    // cycle 9+ tablet_ids for a participant and end a real tablet's leases (at most
    // kMaxHolders holders per participant, the least recently served dropped), or hold every
    // unrated face of a participant for --survey-lease seconds so that the real tablet is
    // told 409 survey-handed-out. The tablet holds the ingest token already (it posts its
    // ratings with it) and the survey page sends its token on every call, so this costs
    // the tablet nothing (GET /v1/survey/config and the faces' SVGs stay public). Not chosen:
    // a public route that leases only for token holders (one route with two behaviours, and
    // faces handed to anonymous callers would not be kept from the tablets), or a cap per
    // client address (an attacker has many addresses).
    route("GET", R"(/v1/survey/next)", "/v1/survey/next", Role::kIngest, 0,
          &IngestRoutes::SurveyNext);
    route("GET", R"(/v1/survey/config)", "/v1/survey/config", Role::kNone, 0,
          &IngestRoutes::SurveyConfig);
    route("POST", R"(/v1/responses)", "/v1/responses", Role::kIngest, batch_bytes,
          &IngestRoutes::PostResponses);
  }

  // The face with its status; the status needs every face (the se fence is over all).
  HttpResponse FaceReply(int status, const std::string& id) const {
    auto all = c_.store->ListFaces();
    if (!all) return ProblemFromStatus(all.error());
    auto states = c_.trainer->FaceStates(*all);
    if (!states) return ProblemFromStatus(states.error());
    for (std::size_t i = 0; i < all->size(); ++i) {
      if ((*all)[i].face.id == id) return JsonReply(status, FaceJson((*all)[i], (*states)[i]));
    }
    return Problem(404, "Not Found", "no face " + id, {{"path.id", "no such face"}});
  }

  ApiContext c_;
  AdaptiveSurveyOptions adaptive_;
  std::shared_ptr<SurveyHandouts> handouts_ = std::make_shared<SurveyHandouts>();
  Counter* accepted_ = nullptr;
  Counter* duplicates_ = nullptr;
  Counter* batches_ = nullptr;
};

}  // namespace

void RegisterIngestRoutes(HttpServer& server, const ApiContext& context) {
  IngestRoutes::Register(server, std::make_shared<IngestRoutes>(context));
}

}  // namespace smiled::server
