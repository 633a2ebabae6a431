// GET /v1/survey/next under --survey-policy sweep and adaptive over HTTP (DESIGN §12): sweep
// answers exactly as before; adaptive stimuli are ordinary faces for the admin routes (list,
// status filter, relabel, SVG) and take ratings; concurrent tablets create no duplicates.
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "route_test_service.h"
#include "server/survey/adaptive_survey.h"

using nlohmann::json;
using namespace smiled;

namespace {

smiled::test::RouteTestService& Service() {
  static smiled::test::RouteTestService service([] {
    smiled::test::RouteTestServiceOptions o;
    o.dir_template = "smiled-adaptive-routes-XXXXXX";
    o.ingest_routes = true;
    return o;
  }());
  return service;
}

json Get(const std::string& path, int want = 200) {
  auto c = Service().Client();
  auto r = c.Get(path);
  REQUIRE(r);
  INFO(path << " -> " << r->body);
  REQUIRE(r->status == want);
  return json::parse(r->body);
}

std::vector<std::string> FaceIds(const json& next) {
  std::vector<std::string> ids;
  for (const auto& f : next["faces"]) ids.push_back(f["id"].get<std::string>());
  return ids;
}

}  // namespace

TEST_CASE("survey routes: --survey-policy sweep answers as before", "[adaptive]") {
  auto& svc = Service();
  svc.config().survey_policy = "sweep";
  const json next = Get("/v1/survey/next?participant_id=route-sweep&count=50");
  auto want = svc.store().SurveyNextFaces("route-sweep", 50);
  REQUIRE(want);
  std::vector<std::string> ids;
  for (const auto& f : *want) ids.push_back(f.face.id);
  CHECK(FaceIds(next) == ids);
  CHECK_FALSE(next.contains("policy"));
  CHECK(next["face"].size() == 3);  // id, features, svg: the shape of before
  svc.config().survey_policy = "adaptive";
}

TEST_CASE("survey routes: adaptive stimuli are ordinary faces", "[adaptive]") {
  auto& svc = Service();
  svc.config().survey_policy = "adaptive";
  const std::string ask = "/v1/survey/next?participant_id=route-a&count=10&tablet_id=tab-a";
  const json next = Get(ask);
  CHECK(next["policy"] == "adaptive");
  CHECK(next["model_version"] == svc.models().CurrentVersion());
  CHECK(Get(ask) == next);  // deterministic for one tablet (its hand-out, issue 15)
  std::string adaptive_id;
  int sweep = 0;
  for (const auto& f : next["faces"]) {
    sweep += f["pick"] == "sweep";
    if (f["label"].get<std::string>().rfind("adaptive", 0) == 0) {
      CHECK(f["pick"] == "acquisition");
      adaptive_id = f["id"].get<std::string>();
    }
  }
  CHECK(sweep == 2);  // 20 % of 10
  REQUIRE_FALSE(adaptive_id.empty());
  // Listed, pending, with its label; its SVG is served; an admin may relabel it.
  const json pending = Get("/v1/faces?status=pending");
  bool listed = false;
  for (const auto& f : pending["faces"]) {
    if (f["id"] == adaptive_id) {
      listed = true;
      CHECK(f["n"] == 0);
      CHECK(f["label"].get<std::string>().rfind("adaptive", 0) == 0);
    }
  }
  CHECK(listed);
  auto c = svc.Client();
  auto svg = c.Get("/v1/faces/" + adaptive_id + ".svg");
  REQUIRE(svg);
  CHECK(svg->status == 200);
  const json face = Get("/v1/faces/" + adaptive_id);
  json put = {{"features", face["features"]}, {"label", "adaptive (checked by hand)"}};
  auto r = c.Put("/v1/faces/" + adaptive_id, put.dump(), "application/json");
  REQUIRE(r);
  CHECK(r->status == 200);
  CHECK(Get("/v1/faces/" + adaptive_id)["label"] == "adaptive (checked by hand)");
  // A rating of it is stored like any other, and the participant is not asked again.
  json batch = {{"responses",
                 {{{"id", "6a1f0c1e-0000-4000-8000-000000000001"},
                   {"face_id", adaptive_id},
                   {"participant_id", "route-a"},
                   {"quality", 5},
                   {"intent", "happy"},
                   {"created_at", "2026-12-19T10:00:00Z"}}}}};
  auto posted = c.Post("/v1/responses", batch.dump(), "application/json");
  REQUIRE(posted);
  CHECK(posted->status == 200);
  CHECK(Get("/v1/faces/" + adaptive_id)["n"] == 1);
  const json after = Get("/v1/survey/next?participant_id=route-a&count=50&tablet_id=tab-a");
  for (const auto& id : FaceIds(after)) CHECK(id != adaptive_id);
}

TEST_CASE("survey routes: 8 concurrent tablets create no duplicate stimuli", "[adaptive]") {
  auto& svc = Service();
  svc.config().survey_policy = "adaptive";
  std::vector<std::thread> threads;
  std::vector<int> ok(8, 0);
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&, t] {
      auto c = svc.Client();
      for (int i = 0; i < 3; ++i) {
        // Two tablets per participant: the same spots are wanted at the same moment.
        auto r =
            c.Get("/v1/survey/next?participant_id=route-c" + std::to_string(t / 2) + "&count=4");
        if (r && r->status == 200) ++ok[t];
      }
    });
  }
  for (auto& th : threads) th.join();
  for (int v : ok) CHECK(v == 3);
  auto faces = svc.store().ListFaces();
  REQUIRE(faces);
  auto model = svc.models().Current();
  REQUIRE(model);
  std::int64_t adaptive = 0;
  for (std::size_t i = 0; i < faces->size(); ++i) {
    if (!server::storage::IsAdaptiveLabel((*faces)[i].face.label)) continue;
    ++adaptive;
    for (std::size_t j = 0; j < faces->size(); ++j) {
      if (i == j) continue;
      CHECK(server::BoxDistance(model->scaling(), (*faces)[i].face.features,
                                (*faces)[j].face.features) >= svc.config().adaptive_min_distance);
    }
  }
  CHECK(adaptive > 0);
  CHECK(adaptive <= svc.config().adaptive_max_faces);
}
