// tests/server/animation_routes_test.cpp — GET /v1/rigs/{id}/animations (DESIGN §13)
// against an in-process server on an ephemeral port: the contract's fields, clips neutral
// at both ends that hold exactly the apex of the rig smiles route (the same sampling and
// solve), weights inside the rig's [0, 1] box, the velocity peak early in the onset, the
// delay on its side and within bounds, byte-identical answers per seed, and the 422s.
#include <algorithm>
#include <cmath>
#include <set>
#include <string>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

// After the Eigen-using headers: it includes httplib.h (see route_test_service.h).
#include "rig_fixture.h"
#include "route_test_service.h"

namespace {

using nlohmann::json;
using namespace smiled;

test::RouteTestService& TheService() {
  static test::RouteTestService service(
      {.dir_template = "smiled-anim-XXXXXX", .read_timeout_s = 60});
  return service;
}

// A symmetric two-sided rig (IPD 6.5): smile, stretch and upper-up per side, and the jaw.
json TwoSidedRig() {
  auto v = [](double x, double y, double z) { return json::array({x, y, z}); };
  auto shape = [](const char* name, json deltas) {
    return json{{"name", name}, {"deltas", std::move(deltas)}};
  };
  return {{"name", "two-sided"},
          {"units", "cm"},
          {"control_points", test::SymmetricFacePoints()},
          {"blendshapes",
           json::array({shape("mouthSmileLeft", {{"mouth_corner_left", v(0.6, 0.9, -0.3)}}),
                        shape("mouthSmileRight", {{"mouth_corner_right", v(-0.6, 0.9, -0.3)}}),
                        shape("mouthStretchLeft", {{"mouth_corner_left", v(0.5, -0.3, 0)}}),
                        shape("mouthStretchRight", {{"mouth_corner_right", v(-0.5, -0.3, 0)}}),
                        shape("mouthUpperUpLeft", {{"upper_lip", v(0.05, 0.15, 0)}}),
                        shape("mouthUpperUpRight", {{"upper_lip", v(-0.05, 0.15, 0)}}),
                        shape("jawOpen", {{"lower_lip", v(0, -1.6, -0.4)},
                                          {"mouth_corner_left", v(-0.1, -0.4, 0)},
                                          {"mouth_corner_right", v(0.1, -0.4, 0)}})})}};
}

struct Reply {
  int status = 0;
  std::string text;
  json body;
};

Reply Get(const std::string& path) {
  auto r = TheService().Client().Get(path.c_str());
  REQUIRE(r);
  return {r->status, r->body, json::parse(r->body, nullptr, false)};
}

const std::string& RigId() {
  static const std::string id = [] {
    auto r = TheService().Client().Post("/v1/rigs", TwoSidedRig().dump(), "application/json");
    REQUIRE(r);
    REQUIRE((r->status == 201 || r->status == 200));
    return json::parse(r->body)["id"].get<std::string>();
  }();
  return id;
}

std::string Path(const std::string& query) {
  return "/v1/rigs/" + RigId() + "/animations?" + query;
}

// The first frame index at which a curve is above zero.
std::size_t FirstMoving(const std::vector<double>& c) {
  for (std::size_t k = 0; k < c.size(); ++k) {
    if (c[k] > 0.0) return k;
  }
  return c.size();
}

TEST_CASE("animations: contract fields; clips neutral at both ends, hold the smiles' apex",
          "[animations]") {
  const Reply a = Get(Path("level=High&count=4&seed=3&fps=30"));
  REQUIRE(a.status == 200);
  for (const char* k : {"model_version", "level", "seed", "rig", "fps", "clips"}) {
    CHECK(a.body.contains(k));
  }
  CHECK(a.body["level"] == "High");
  CHECK(a.body["seed"] == 3);
  CHECK(a.body["rig"] == RigId());
  CHECK(a.body["fps"] == 30.0);
  REQUIRE(a.body["clips"].size() == 4);
  // The same sampling and solve as the rig smiles route.
  const Reply smiles = Get("/v1/rigs/" + RigId() + "/smiles?level=High&count=4&seed=3");
  REQUIRE(smiles.status == 200);
  std::set<std::string> sides;
  for (std::size_t i = 0; i < 4; ++i) {
    const json& clip = a.body["clips"][i];
    const json& smile = smiles.body["smiles"][i];
    CHECK(clip["point"] == smile["point"]);
    CHECK(clip["residual"] == smile["residual"]);
    CHECK(clip["confidence"].is_number());
    const auto times = clip["times"].get<std::vector<double>>();
    REQUIRE(times.size() > 10);
    CHECK(times.front() == 0.0);
    for (std::size_t k = 1; k < times.size(); ++k) {
      CHECK(times[k] - times[k - 1] == Approx(1.0 / 30).margin(1e-12));
    }
    // Every shape the solve moves has a curve, and the apex is the solved weight.
    CHECK(clip["weights"].size() == smile["shapes"].size());
    CHECK(clip["apex"].size() == smile["shapes"].size());
    bool reached = false;
    for (std::size_t k = 0; k < times.size(); ++k) {
      bool all = true;
      for (const auto& [name, values] : clip["weights"].items()) {
        const double w = values[k].get<double>();
        const double apex = clip["apex"][name].get<double>();
        CHECK(w >= 0.0);  // the rig's box [0, 1] at every frame
        CHECK(w <= 1.0);
        CHECK(w <= apex);
        all = all && w == apex;
      }
      reached = reached || all;
    }
    CHECK(reached);
    for (const auto& [name, values] : clip["weights"].items()) {
      CHECK(clip["apex"][name] == smile["weights"][name]);
      REQUIRE(values.size() == times.size());
      CHECK(values.front() == 0.0);
      CHECK(values.back() == 0.0);
    }
    const double ms = clip["delay"]["ms"].get<double>();
    CHECK(ms >= 0.0);
    CHECK(ms < 125.0);
    sides.insert(clip["delay"]["side"].get<std::string>());
  }
  for (const std::string& s : sides) CHECK((s == "left" || s == "right"));
}

TEST_CASE("animations: the delayed side starts later by the delay; 0 is mirrored", "[animations]") {
  // 200 fps: 5 ms frames. count 8 sees both sides.
  const Reply a = Get(Path("level=High&count=8&seed=11&fps=200&asymmetry_ms=100&hold_ms=200"));
  REQUIRE(a.status == 200);
  std::set<std::string> sides;
  for (const json& clip : a.body["clips"]) {
    const std::string side = clip["delay"]["side"];
    const double ms = clip["delay"]["ms"];
    CHECK(ms >= 0.0);
    CHECK(ms < 100.0);
    sides.insert(side);
    const std::string late = side == "left" ? "mouthSmileLeft" : "mouthSmileRight";
    const std::string early = side == "left" ? "mouthSmileRight" : "mouthSmileLeft";
    const auto l = clip["weights"][late].get<std::vector<double>>();
    const auto e = clip["weights"][early].get<std::vector<double>>();
    if (clip["apex"][late] == 0.0 || clip["apex"][early] == 0.0) continue;
    CHECK(FirstMoving(e) == 1);
    CHECK(static_cast<double>(FirstMoving(l)) == Approx(ms / 5 + 1).margin(1.0));
    // Velocity peak (largest frame-to-frame rise) in the first half of the 400 ms onset.
    std::size_t peak = 0;
    for (std::size_t k = 1; k + 1 < e.size(); ++k) {
      if (e[k + 1] - e[k] > e[peak + 1] - e[peak]) peak = k;
    }
    CHECK(peak > 0);
    CHECK(peak < 40);  // 40 frames = 200 ms
  }
  CHECK(sides == std::set<std::string>{"left", "right"});

  const Reply m = Get(Path("level=High&count=2&seed=11&fps=200&asymmetry_ms=0"));
  REQUIRE(m.status == 200);
  for (const json& clip : m.body["clips"]) {
    CHECK(clip["delay"]["side"] == "none");
    CHECK(clip["delay"]["ms"] == 0.0);
    CHECK(FirstMoving(clip["weights"]["mouthSmileLeft"].get<std::vector<double>>()) ==
          FirstMoving(clip["weights"]["mouthSmileRight"].get<std::vector<double>>()));
  }
}

TEST_CASE("animations: the same seed gives the same bytes", "[animations]") {
  const std::string path = Path("level=High&count=3&seed=5&fps=24&onset_ms=300");
  const Reply a = Get(path);
  const Reply b = Get(path);
  REQUIRE(a.status == 200);
  CHECK(a.text == b.text);
  CHECK(Get(Path("level=High&count=3&seed=6&fps=24&onset_ms=300")).text != a.text);
}

// The first errors[].path of a 422.
std::string ErrorPath(const Reply& r) {
  if (r.status != 422 || !r.body.contains("errors") || r.body["errors"].empty()) return "?";
  return r.body["errors"][0]["path"].get<std::string>();
}

TEST_CASE("animations: bad parameters are 422 naming the field", "[animations]") {
  CHECK(ErrorPath(Get(Path("level=High&fps=0"))) == "query.fps");
  CHECK(ErrorPath(Get(Path("level=High&fps=241"))) == "query.fps");
  CHECK(ErrorPath(Get(Path("level=High&fps=abc"))) == "query.fps");
  CHECK(ErrorPath(Get(Path("level=High&onset_ms=0"))) == "query.onset_ms");
  CHECK(ErrorPath(Get(Path("level=High&onset_ms=nan"))) == "query.onset_ms");
  CHECK(ErrorPath(Get(Path("level=High&offset_ms=20000"))) == "query.offset_ms");
  CHECK(ErrorPath(Get(Path("level=High&hold_ms=-1"))) == "query.hold_ms");
  CHECK(ErrorPath(Get(Path("level=High&hold_ms=50"))) == "query.hold_ms");  // < asymmetry
  // Found by probing: fps = 0.0001 gave frames 10,000 s apart, a clip that never smiled;
  // and a hold shorter than one frame past the delay has no frame at the full apex.
  CHECK(ErrorPath(Get(Path("level=High&fps=0.0001"))) == "query.fps");
  // A second '=' in a pair is refused: the HTTP parser keeps what follows the last one, so
  // "fps=30;fps=60" answered at 60 fps (probing).
  CHECK(ErrorPath(Get(Path("level=High&fps=30;fps=60"))) == "query.fps");
  CHECK(ErrorPath(Get(Path("level=High&count=2;seed=5"))) == "query.count");
  CHECK(ErrorPath(Get(Path("level=High;count=2"))) == "query.level");
  CHECK(Get(Path("level=High&fps=30%3D")).status == 422);  // encoded: one '=', a bad number
  CHECK(ErrorPath(Get(Path("level=High&fps=0.5"))) == "query.fps");
  CHECK(Get(Path("level=High&fps=1&hold_ms=1125")).status == 200);
  CHECK(ErrorPath(Get(Path("level=High&fps=30&hold_ms=150"))) == "query.hold_ms");  // < 125 + 33.3
  CHECK(ErrorPath(Get(Path("level=High&fps=240&onset_ms=0.001&hold_ms=0&offset_ms=0.001&"
                           "asymmetry_ms=0"))) == "query.hold_ms");
  CHECK(ErrorPath(Get(Path("level=High&asymmetry_ms=1001"))) == "query.asymmetry_ms");
  CHECK(ErrorPath(Get(Path("level=High&count=0"))) == "query.count");
  CHECK(ErrorPath(Get(Path("level=High&frobnicate=1"))) == "query.frobnicate");
  CHECK(ErrorPath(Get(Path("count=1"))) == "query.level");
  // The answer's size is bounded before any work: 1000 × 2401 frames × 7 shapes.
  const Reply big = Get(Path("level=High&count=1000&fps=240&hold_ms=9000"));
  CHECK(ErrorPath(big) == "query.count");
  CHECK(big.text.find("exceeds") != std::string::npos);
  CHECK(Get("/v1/rigs/rig_nope/animations?level=High").status == 404);
}

TEST_CASE("animations: format=gltf needs a rig registered from a GLB", "[animations]") {
  // A JSON rig has no glTF asset: 409 naming format, not an empty or made-up GLB.
  const Reply json_rig = Get(Path("level=High&format=gltf"));
  CHECK(json_rig.status == 409);
  REQUIRE(json_rig.body.contains("errors"));
  CHECK(json_rig.body["errors"][0]["path"] == "query.format");
  CHECK(json_rig.body["detail"].get<std::string>().find("format=json") != std::string::npos);
  CHECK(ErrorPath(Get(Path("level=High&format=xml"))) == "query.format");
  // format=json is the default answer.
  CHECK(Get(Path("level=High&seed=4&format=json")).text == Get(Path("level=High&seed=4")).text);
}

}  // namespace
