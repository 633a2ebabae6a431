// tests/server/spread_routes_test.cpp — spread=true (DESIGN §13) on GET /v1/smiles, GET
// /v1/rigs/{id}/smiles and GET /v1/rigs/{id}/animations against an in-process server: the
// set is drawn from the sampler's own pool (a subset of the iid draws of 50 × count with the
// same seed), its min_distance is the smallest pairwise distance of the returned points in
// the model's scaled space, and for count = 8 and 32 the median over 20 seeds is at least
// twice that of iid draws.
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "smiled/scaling.h"

// After the Eigen-using headers: it includes httplib.h (see route_test_service.h).
#include "rig_fixture.h"
#include "route_test_service.h"

namespace {

using nlohmann::json;
using namespace smiled;

test::RouteTestService& TheService() {
  static test::RouteTestService service(
      {.dir_template = "smiled-spread-XXXXXX", .read_timeout_s = 60});
  return service;
}

json GetJson(const std::string& path, int want = 200) {
  auto r = TheService().Client().Get(path.c_str());
  REQUIRE(r);
  INFO(path << " -> " << r->body.substr(0, 300));
  REQUIRE(r->status == want);
  return json::parse(r->body);
}

// The smallest pairwise distance of the points in the served model's scaled space.
double MinScaledDistance(const json& points) {
  const Scaling& scaling = TheService().models().Current()->scaling();
  std::vector<Eigen::VectorXd> scaled;
  for (const json& p : points) {
    const Eigen::Vector3d raw(p["lip_corner_angle"].get<double>(),
                              p["lip_corner_extension"].get<double>(),
                              p["dental_show"].get<double>());
    scaled.push_back(scaling.Forward(raw));
  }
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < scaled.size(); ++i) {
    for (std::size_t j = i + 1; j < scaled.size(); ++j) {
      best = std::min(best, (scaled[i] - scaled[j]).norm());
    }
  }
  return best;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return 0.5 * (v[(v.size() - 1) / 2] + v[v.size() / 2]);
}

TEST_CASE("spread: median min_distance is at least 2x that of iid draws (count 8, 32)",
          "[spread_routes]") {
  for (const int count : {8, 32}) {
    std::vector<double> spread, iid;
    for (int seed = 1; seed <= 20; ++seed) {
      const std::string q =
          "/v1/smiles?level=High&count=" + std::to_string(count) + "&seed=" + std::to_string(seed);
      const json s = GetJson(q + "&spread=true");
      REQUIRE(s["points"].size() == static_cast<std::size_t>(count));
      CHECK(s["spread"] == true);
      CHECK(s["min_distance"].get<double>() ==
            Approx(MinScaledDistance(s["points"])).epsilon(1e-9));
      spread.push_back(s["min_distance"].get<double>());
      iid.push_back(MinScaledDistance(GetJson(q)["points"]));
    }
    INFO("count " << count << ": median spread " << Median(spread) << ", iid " << Median(iid));
    CHECK(Median(spread) >= 2.0 * Median(iid));
  }
}

TEST_CASE("spread: the set comes from the sampler's pool and is deterministic", "[spread_routes]") {
  const json s = GetJson("/v1/smiles?level=High&count=5&seed=9&spread=true");
  CHECK(GetJson("/v1/smiles?level=High&count=5&seed=9&spread=true") == s);
  const json pool = GetJson("/v1/smiles?level=High&count=250&seed=9");
  for (const json& p : s["points"]) {
    const bool found =
        std::any_of(pool["points"].begin(), pool["points"].end(), [&](const json& q) {
          return q["lip_corner_angle"] == p["lip_corner_angle"] &&
                 q["lip_corner_extension"] == p["lip_corner_extension"] &&
                 q["dental_show"] == p["dental_show"];
        });
    CHECK(found);
  }
  // The first point of the set is the pool's first draw.
  CHECK(s["points"][0]["lip_corner_angle"] == pool["points"][0]["lip_corner_angle"]);
  CHECK(!GetJson("/v1/smiles?level=High&count=5&seed=9").contains("min_distance"));
}

TEST_CASE("spread: rig smiles and animations take spread=true; bad values are 422",
          "[spread_routes]") {
  const json rig = test::ThreeShapeSmileRig("spread-rig");
  auto r = TheService().Client().Post("/v1/rigs", rig.dump(), "application/json");
  REQUIRE(r);
  const std::string id = json::parse(r->body)["id"];
  const json set = GetJson("/v1/smiles?level=High&count=6&seed=4&spread=true");
  const json smiles = GetJson("/v1/rigs/" + id + "/smiles?level=High&count=6&seed=4&spread=true");
  const json anim = GetJson("/v1/rigs/" + id + "/animations?level=High&count=6&seed=4&spread=true");
  CHECK(smiles["min_distance"] == set["min_distance"]);
  CHECK(anim["min_distance"] == set["min_distance"]);
  for (std::size_t i = 0; i < 6; ++i) {
    CHECK(smiles["smiles"][i]["point"]["dental_show"] == set["points"][i]["dental_show"]);
    CHECK(anim["clips"][i]["point"]["dental_show"] == set["points"][i]["dental_show"]);
  }
  const json bad = GetJson("/v1/smiles?level=High&spread=yes", 422);
  CHECK(bad["errors"][0]["path"] == "query.spread");
  const json big = GetJson("/v1/smiles?level=High&count=201&spread=true", 422);
  CHECK(big["errors"][0]["path"] == "query.count");
  CHECK(GetJson("/v1/smiles?level=High&count=1&seed=2&spread=true")["min_distance"].is_null());
}

}  // namespace
