// Faces, the survey and responses: PUT/GET /v1/faces..., GET /v1/survey/next,
// GET /v1/survey/config, POST /v1/responses (DESIGN §6, proto/openapi.json).
#include <algorithm>
#include <cctype>
#include <cmath>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "server/api/api.h"
#include "server/api/api_util.h"
#include "server/model/model_json.h"
#include "server/web/web_routes.h"

namespace smiled::server {
namespace {

using nlohmann::json;

constexpr std::size_t kBodyFace = 16 << 10;

bool IsFaceId(std::string_view id) {
  if (id.empty() || id.size() > 64) return false;
  return std::all_of(id.begin(), id.end(),
                     [](unsigned char c) { return std::isalnum(c) || c == '_' || c == '-'; });
}

bool IsParticipantId(std::string_view id) {
  if (id.empty() || id.size() > 128) return false;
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

// RFC 3339 date-time: YYYY-MM-DDTHH:MM:SS[.frac](Z|±HH:MM), with field ranges checked.
bool IsRfc3339(std::string_view s) {
  auto digits = [&](std::size_t at, std::size_t n, int lo, int hi) {
    if (at + n > s.size()) return false;
    int v = 0;
    for (std::size_t i = at; i < at + n; ++i) {
      if (!std::isdigit(static_cast<unsigned char>(s[i]))) return false;
      v = v * 10 + (s[i] - '0');
    }
    return v >= lo && v <= hi;
  };
  if (s.size() < 20 || s.size() > 40) return false;
  if (!digits(0, 4, 0, 9999) || s[4] != '-' || !digits(5, 2, 1, 12) || s[7] != '-' ||
      !digits(8, 2, 1, 31) || (s[10] != 'T' && s[10] != 't') || !digits(11, 2, 0, 23) ||
      s[13] != ':' || !digits(14, 2, 0, 59) || s[16] != ':' || !digits(17, 2, 0, 60)) {
    return false;
  }
  std::size_t i = 19;
  if (i < s.size() && s[i] == '.') {
    ++i;
    const std::size_t start = i;
    while (i < s.size() && std::isdigit(static_cast<unsigned char>(s[i]))) ++i;
    if (i == start) return false;
  }
  if (i < s.size() && (s[i] == 'Z' || s[i] == 'z')) return i + 1 == s.size();
  if (i < s.size() && (s[i] == '+' || s[i] == '-')) {
    return i + 6 == s.size() && digits(i + 1, 2, 0, 23) && s[i + 3] == ':' &&
           digits(i + 4, 2, 0, 59);
  }
  return false;
}

json NullableNumber(bool present, double v) { return present ? json(v) : json(nullptr); }

json FaceJson(const storage::FaceWithAggregate& f, const FaceState& state) {
  const auto& a = f.aggregate;
  const double features[3] = {f.face.features.lip_corner_angle,
                              f.face.features.lip_corner_extension, f.face.features.dental_show};
  json j = {{"id", f.face.id},
            {"label", f.face.label},
            {"features", FeaturesToJson(features)},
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
  explicit IngestRoutes(const ApiContext& c) : c_(c) {}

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
    double f[3];
    if (Status s = FaceFeaturesFromJson(body->value("features", json()), "features", f); !s.ok()) {
      return ProblemFromStatus(s);
    }
    face.features = {f[0], f[1], f[2]};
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
    point.lip_corner_angle = face->face.features.lip_corner_angle;
    point.lip_corner_extension = face->face.features.lip_corner_extension;
    point.dental_show = face->face.features.dental_show;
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

  HttpResponse SurveyNext(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {"participant_id"}); !s.ok()) return ProblemFromStatus(s);
    auto participant = req.Query("participant_id");
    if (!participant) {
      return ValidationProblem("participant_id is required",
                               {{"query.participant_id", "is required"}});
    }
    if (!IsParticipantId(*participant)) {
      return ValidationProblem("invalid participant id",
                               {{"query.participant_id", "must match ^[A-Za-z0-9._:@-]{1,128}$"}});
    }
    auto next = c_.store->SurveyNext(*participant);
    if (!next) return ProblemFromStatus(next.error());
    if (!*next) {
      return Problem(404, "Survey complete",
                     "participant " + *participant + " has rated every face", {},
                     "urn:smiled:problem:survey-complete");
    }
    const auto& f = (*next)->face;
    const double features[3] = {f.features.lip_corner_angle, f.features.lip_corner_extension,
                                f.features.dental_show};
    return JsonReply(200, {{"face",
                            {{"id", f.id},
                             {"features", FeaturesToJson(features)},
                             {"svg", "/v1/faces/" + f.id + ".svg"}}},
                           {"participant_id", *participant}});
  }

  HttpResponse SurveyConfig(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {}); !s.ok()) return ProblemFromStatus(s);
    return JsonReply(
        200, {{"quality", {{"min", c_.config->quality_min}, {"max", c_.config->quality_max}}},
              {"intents", c_.config->intents}});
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
    std::vector<std::pair<std::size_t, std::string>> face_refs;  // (item, face_id)
    batch.reserve(it->size());
    for (std::size_t i = 0; i < it->size(); ++i) {
      const json& item = (*it)[i];
      const std::string at = Index("responses", i);
      if (!item.is_object()) {
        errors.push_back({at, "must be an object"});
        continue;
      }
      storage::Response r;
      const std::size_t before = errors.size();
      for (auto f = item.begin(); f != item.end(); ++f) {
        static const char* kKnown[] = {"id",      "face_id", "participant_id",
                                       "quality", "intent",  "created_at"};
        if (std::none_of(std::begin(kKnown), std::end(kKnown),
                         [&](const char* k) { return f.key() == k; })) {
          errors.push_back({Join(at, f.key()), "is not a known field"});
        }
      }
      auto text = [&](const char* name, auto valid, const char* rule) -> std::string {
        auto v = item.find(name);
        if (v == item.end()) {
          errors.push_back({Join(at, name), "is required"});
        } else if (!v->is_string() || !valid(v->get<std::string>())) {
          errors.push_back({Join(at, name), rule});
        } else {
          return v->get<std::string>();
        }
        return {};
      };
      r.id = text("id", IsUuid, "must be a UUID (8-4-4-4-12 hex digits)");
      r.face_id = text("face_id", IsFaceId, "must match ^[A-Za-z0-9_-]{1,64}$");
      if (!r.face_id.empty()) face_refs.emplace_back(i, r.face_id);
      r.participant_id =
          text("participant_id", IsParticipantId, "must match ^[A-Za-z0-9._:@-]{1,128}$");
      r.created_at = text("created_at", IsRfc3339, "must be an RFC 3339 date-time");
      const auto& intents = c_.config->intents;
      r.intent = text(
          "intent",
          [&](const std::string& s) {
            return std::find(intents.begin(), intents.end(), s) != intents.end();
          },
          "must be one of the configured intents");
      auto q = item.find("quality");
      if (q == item.end()) {
        errors.push_back({Join(at, "quality"), "is required"});
      } else if (!q->is_number_integer() || q->get<std::int64_t>() < c_.config->quality_min ||
                 q->get<std::int64_t>() > c_.config->quality_max) {
        errors.push_back(
            {Join(at, "quality"), fmt::format("must be an integer in [{}, {}]",
                                              c_.config->quality_min, c_.config->quality_max)});
      } else {
        r.quality = q->get<std::int64_t>();
      }
      if (errors.size() == before) batch.push_back(std::move(r));
    }
    // Unknown faces are listed with the other errors (the store checks again, atomically).
    std::vector<std::string> face_ids;
    face_ids.reserve(face_refs.size());
    for (const auto& ref : face_refs) face_ids.push_back(ref.second);
    auto missing = c_.store->MissingFaces(std::move(face_ids));
    if (!missing) return ProblemFromStatus(missing.error());
    if (!missing->empty()) {
      const std::set<std::string> unknown(missing->begin(), missing->end());
      for (const auto& [i, face_id] : face_refs) {
        if (unknown.count(face_id) != 0) {
          errors.push_back(
              {Join(Index("responses", i), "face_id"), fmt::format("unknown face '{}'", face_id)});
        }
      }
    }
    if (!errors.empty()) {
      // The count first: the order of evaluation of the arguments is unspecified.
      std::string detail = fmt::format("{} invalid field(s); nothing was stored", errors.size());
      return ValidationProblem(std::move(detail), std::move(errors));
    }
    // The same id twice in one batch with different content is a conflict too.
    auto result = c_.store->InsertResponses(std::move(batch));
    if (!result) {
      const Status& s = result.error();
      if (s.code() == StatusCode::kAlreadyExists) {
        return Problem(409, "Conflict",
                       s.message() + "; nothing was stored (a response id can be used once)",
                       {{s.field(), s.message()}});
      }
      if (s.code() == StatusCode::kInvalidArgument) {
        return ValidationProblem(s.message() + "; nothing was stored", {{s.field(), s.message()}});
      }
      return ProblemFromStatus(s);
    }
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
    route("GET", R"(/v1/survey/next)", "/v1/survey/next", Role::kNone, 0,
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
  Counter* accepted_ = nullptr;
  Counter* duplicates_ = nullptr;
  Counter* batches_ = nullptr;
};

}  // namespace

void RegisterIngestRoutes(HttpServer& server, const ApiContext& context) {
  IngestRoutes::Register(server, std::make_shared<IngestRoutes>(context));
}

}  // namespace smiled::server
