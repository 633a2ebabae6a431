// tests/server/character_routes_test.cpp — character= (DESIGN §13) on GET /v1/smiles, GET
// /v1/rigs/{id}/smiles and GET /v1/rigs/{id}/animations against an in-process server: the
// base is the same across calls, seeds, routes and a restart on the same database (a fresh
// registry rebuilding the persisted version, a fresh server); 100 ids give 100 bases; every
// smile lies within style_radius of the base in the model's scaled space and inside the
// region sampled (checked with the model's own PVL and perception answers at the reported
// point); bad parameters are 422 naming the field.
#include <algorithm>
#include <cmath>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "smiled/character.h"
#include "smiled/scaling.h"

// After the Eigen-using headers: it includes httplib.h (see route_test_service.h).
#include "rig_fixture.h"
#include "route_test_service.h"

namespace {

using nlohmann::json;
using namespace smiled;

test::RouteTestService& TheService() {
  static test::RouteTestService service(
      {.dir_template = "smiled-character-XXXXXX", .read_timeout_s = 60});
  return service;
}

json Get(httplib::Client& client, const std::string& path, int want = 200) {
  auto r = client.Get(path.c_str());
  REQUIRE(r);
  INFO(path << " -> " << r->body.substr(0, 400));
  REQUIRE(r->status == want);
  return json::parse(r->body);
}

json GetJson(const std::string& path, int want = 200) {
  auto client = TheService().Client();
  return Get(client, path, want);
}

Eigen::Vector3d Raw(const json& p) {
  return {p["lip_corner_angle"].get<double>(), p["lip_corner_extension"].get<double>(),
          p["dental_show"].get<double>()};
}

Eigen::VectorXd Scaled(const json& p) {
  return TheService().models().Current()->scaling().Forward(Raw(p));
}

// Whether the model puts raw point `p` in the region the answer says it sampled.
bool InRegion(const json& answer, const json& p) {
  const auto model = TheService().models().Current();
  const int level = answer["level_index"].get<int>();
  const Eigen::Vector3d raw = Raw(p);
  const Eigen::VectorXd scaled = model->scaling().Forward(raw);
  if ((scaled.array() < model->data().domain_lower().array()).any() ||
      (scaled.array() > model->data().domain_upper().array()).any()) {
    return false;
  }
  if (answer["region"] == "pvl") {
    auto in = model->Predict(level, raw.data(), {});
    if (!in || !*in) return false;
  }
  const double c = answer["min_confidence"].get<double>();
  if (c <= 0 && answer["region"] == "pvl") return true;
  auto perceived = model->Perceive(raw.data());
  return perceived && perceived->confidence[static_cast<std::size_t>(level)] >= c;
}

TEST_CASE("character: the same id gives the same base across calls, seeds and routes",
          "[character_routes]") {
  const json a = GetJson("/v1/smiles?level=High&count=4&seed=1&character=hero");
  const json b = GetJson("/v1/smiles?level=High&count=4&seed=2&character=hero");
  REQUIRE(a.contains("character"));
  CHECK(a["character"]["id"] == "hero");
  CHECK(a["character"]["base"] == b["character"]["base"]);
  CHECK(a["character"]["anchor"] == b["character"]["anchor"]);
  CHECK(a["points"] != b["points"]);  // the seed varies the jitter
  CHECK(GetJson("/v1/smiles?level=High&count=4&seed=1&character=hero") == a);
  CHECK(GetJson("/v1/smiles?level=High&count=4&seed=1&character=hero&style_radius=0.05") == a);
  // Another level is another base; the level may be given by index.
  const json low = GetJson("/v1/smiles?level=0&count=1&seed=1&character=hero");
  CHECK(low["character"]["base"] != a["character"]["base"]);
  const json by_index = GetJson("/v1/smiles?level=" + std::to_string(a["level_index"].get<int>()) +
                                "&count=4&seed=1&character=hero");
  CHECK(by_index["character"] == a["character"]);

  const json rig = test::ThreeShapeSmileRig("character-rig");
  auto r = TheService().Client().Post("/v1/rigs", rig.dump(), "application/json");
  REQUIRE(r);
  REQUIRE(r->status == 201);
  const std::string id = json::parse(r->body)["id"];
  const json smiles =
      GetJson("/v1/rigs/" + id + "/smiles?level=High&count=4&seed=1&character=hero");
  const json anim =
      GetJson("/v1/rigs/" + id + "/animations?level=High&count=4&seed=1&character=hero");
  CHECK(smiles["character"] == a["character"]);
  CHECK(anim["character"] == a["character"]);
  for (std::size_t i = 0; i < 4; ++i) {
    CHECK(smiles["smiles"][i]["point"]["dental_show"] == a["points"][i]["dental_show"]);
    CHECK(anim["clips"][i]["point"]["lip_corner_angle"] == a["points"][i]["lip_corner_angle"]);
  }
}

TEST_CASE("character: the base survives a restart on the same database", "[character_routes]") {
  const json before =
      GetJson("/v1/smiles?level=High&count=3&seed=5&character=hero&style_radius=0.1");
  const std::int64_t version = before["model_version"];
  // A restart: a fresh registry rebuilds the persisted version, a fresh server serves it.
  auto metrics = std::make_shared<server::Metrics>();
  server::ModelRegistry registry(server::ModelRegistryOptions{},
                                 server::StoreVersionLoader(TheService().store()), metrics);
  auto model = registry.Version(version);
  REQUIRE(model);
  REQUIRE(model->get() != TheService().models().Current().get());
  REQUIRE(registry.Publish(*model));
  server::ServeConfig config;
  server::ApiContext context{&config, &TheService().store(),          &registry, nullptr, nullptr,
                             metrics, [] { return std::uint64_t{1}; }};
  server::HttpServerOptions h;
  h.threads = 2;
  h.access_log = false;
  server::HttpServer http(h, metrics);
  server::RegisterModelRoutes(http, context);
  REQUIRE(http.Bind("127.0.0.1", 0).ok());
  std::thread thread([&] { (void)http.Listen(); });
  httplib::Client client("127.0.0.1", http.port());
  client.set_read_timeout(60, 0);
  const json after =
      Get(client, "/v1/smiles?level=High&count=3&seed=5&character=hero&style_radius=0.1");
  http.Stop();
  thread.join();
  CHECK(after["model_version"] == version);
  CHECK(after["character"] == before["character"]);
  CHECK(after["points"] == before["points"]);
}

TEST_CASE("character: 100 ids give 100 distinct bases, every smile near its base",
          "[character_routes]") {
  std::set<std::vector<double>> bases;
  int projected = 0;
  for (int i = 0; i < 100; ++i) {
    const std::string q = "/v1/smiles?level=High&count=5&seed=" + std::to_string(i) +
                          "&character=npc-" + std::to_string(i) +
                          (i % 2 ? "&style_radius=0.12" : "");
    const json s = GetJson(q);
    const json& c = s["character"];
    const double radius = c["style_radius"];
    CHECK(radius == (i % 2 ? 0.12 : kDefaultStyleRadius));
    bases.insert({c["base"]["lip_corner_angle"].get<double>(),
                  c["base"]["lip_corner_extension"].get<double>(),
                  c["base"]["dental_show"].get<double>()});
    INFO(q << " -> " << c.dump());
    CHECK(InRegion(s, c["base"]));
    CHECK(c["fallback"] == false);
    if (c["base_rule"] == "nearest") {
      ++projected;
      CHECK(!InRegion(s, c["anchor"]));
      CHECK(c["distance"].get<double>() > 0);
    } else {
      CHECK(c["base"] == c["anchor"]);
    }
    const Eigen::VectorXd base = Scaled(c["base"]);
    REQUIRE(s["points"].size() == 5);
    for (const json& p : s["points"]) {
      CHECK((Scaled(p) - base).norm() <= radius * (1 + 1e-9));
      CHECK(InRegion(s, p));
    }
  }
  CHECK(bases.size() == 100);
  // Both rules occur on this model (the High region is a part of the domain).
  INFO("projected bases: " << projected);
  CHECK(projected > 0);
  CHECK(projected < 100);
}

TEST_CASE("character: a region that still contains the base keeps it", "[character_routes]") {
  // The PVL region (min_confidence=0) contains the calibrated one (c = 0.9): a base that is
  // its anchor in the smaller region is the same base in the larger one, as for a model
  // version whose region still contains it.
  int kept = 0;
  double worst = 0.0;
  for (int i = 0; i < 24; ++i) {
    const std::string q =
        "/v1/smiles?level=High&count=1&seed=1&character=kept-" + std::to_string(i);
    const json narrow = GetJson(q);
    const json wide = GetJson(q + "&min_confidence=0");
    REQUIRE(narrow["min_confidence"].get<double>() > 0);
    CHECK(wide["character"]["anchor"] == narrow["character"]["anchor"]);
    if (narrow["character"]["base_rule"] == "anchor") {
      ++kept;
      CHECK(wide["character"]["base_rule"] == "anchor");
      CHECK(wide["character"]["base"] == narrow["character"]["base"]);
    }
    if (wide["character"]["base_rule"] == "nearest") {
      CHECK(narrow["character"]["base_rule"] == "nearest");
      // The exact nearest point of the larger region is at least as near the anchor; the
      // search is local (smiled/character.h): measured at most 2.2 % farther over 40 such ids.
      const double w = wide["character"]["distance"], n = narrow["character"]["distance"];
      worst = std::max(worst, w / n - 1);
    }
  }
  INFO("worst relative excess of the larger region's distance: " << worst);
  CHECK(worst <= 0.05);
  CHECK(kept > 0);
}

TEST_CASE("character: bad parameters are 422 naming the field", "[character_routes]") {
  struct Case {
    std::string query;
    std::string field;
  };
  const std::string long_id(kMaxCharacterIdBytes + 1, 'x');
  const std::vector<Case> cases = {
      {"character=", "query.character"},
      {"character=" + long_id, "query.character"},
      {"character=a%01b", "query.character"},
      {"character=a%7Fb", "query.character"},
      {"character=a%C2%85b", "query.character"},  // U+0085 NEL, a C1 control
      {"character=a%C2%9Fb", "query.character"},
      {"character=%FF%FE", "query.character"},
      {"character=hero&style_radius=0", "query.style_radius"},
      {"character=hero&style_radius=-0.1", "query.style_radius"},
      {"character=hero&style_radius=abc", "query.style_radius"},
      {"character=hero&style_radius=nan", "query.style_radius"},
      {"character=hero&style_radius=inf", "query.style_radius"},
      {"character=hero&style_radius=0.51", "query.style_radius"},
      {"style_radius=0.1", "query.style_radius"},
      {"character=hero&spread=true&count=3", "query.spread"},
  };
  for (const Case& c : cases) {
    const json bad = GetJson("/v1/smiles?level=High&" + c.query, 422);
    INFO(c.query << " -> " << bad.dump());
    CHECK(bad["errors"][0]["path"] == c.field);
  }
  // 128 bytes (a multi-byte UTF-8 id) is accepted.
  std::string id;
  for (int i = 0; i < 64; ++i) id += "%C3%B1";
  const json ok = GetJson("/v1/smiles?level=High&character=" + id);
  CHECK(ok["character"]["id"].get<std::string>().size() == kMaxCharacterIdBytes);
}

}  // namespace
