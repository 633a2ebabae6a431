// tests/server/rig_routes_test.cpp — the rig routes (issue 7) against an in-process server
// on an ephemeral port: registration (JSON, GLB errors), listing, deletion, the solve and
// the rig smiles, on a small synthetic rig built here. The shared facecap rig is tested
// in facecap_routes_test.cpp.
#include <atomic>
#include <cmath>
#include <memory>
#include <string>
#include <thread>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "server/api/api_util.h"
#include "server/api/rig_request.h"
#include "server/api/rig_solve.h"
#include "server/rigs/rig_cache.h"
#include "smiled/rig.h"
#include "smiled/rig_io.h"

// After the Eigen-using headers: it includes httplib.h, which pulls in <resolv.h>, whose
// `_res` macro breaks Eigen's declarations.
#include "rig_fixture.h"
#include "route_test_service.h"

namespace {

using nlohmann::json;
using namespace smiled;
using namespace smiled::server;

// The service of this file (tests/server/route_test_service.h): one per test binary
// (training takes a few seconds); tests use distinct rigs.
test::RouteTestService& TheService() {
  static test::RouteTestService service(
      {.dir_template = "smiled-rigs-XXXXXX", .read_timeout_s = 60});
  return service;
}

// A small synthetic rig (IPD 6.5): smile, jaw, stretch and frown shapes acting on the
// mouth points. `tag` changes the name, so each test registers its own rig.
json SyntheticRig(const std::string& tag) {
  auto v = [](double x, double y, double z) { return json::array({x, y, z}); };
  return {
      {"name", "synthetic-" + tag},
      {"units", "cm"},
      {"control_points", test::SymmetricFacePoints()},
      {"blendshapes",
       json::array(
           {{{"name", "mouthSmileLeft"},
             {"source_name", "mouthSmile_L"},
             {"deltas", {{"mouth_corner_left", v(0.6, 0.9, -0.3)}}}},
            {{"name", "mouthSmileRight"},
             {"source_name", "mouthSmile_R"},
             {"deltas", {{"mouth_corner_right", v(-0.6, 0.9, -0.3)}}}},
            {{"name", "jawOpen"},
             {"deltas",
              {{"lower_lip", v(0, -1.6, -0.4)},
               {"mouth_corner_left", v(-0.1, -0.4, 0)},
               {"mouth_corner_right", v(0.1, -0.4, 0)}}}},
            {{"name", "mouthStretchLeft"}, {"deltas", {{"mouth_corner_left", v(0.5, -0.4, 0)}}}},
            {{"name", "mouthFrownLeft"}, {"deltas", {{"mouth_corner_left", v(0.1, -0.6, 0)}}}},
            {{"name", "mouthUpperUpLeft"}, {"deltas", {{"upper_lip", v(0, 0.3, 0)}}}}})}};
}

// The features of a rig at named weights (through core, as the oracle).
json FeaturesAt(const json& rig, const std::vector<std::pair<std::string, double>>& weights) {
  auto parsed = ParseCompactRig(rig.dump());
  REQUIRE(parsed);
  auto w = WeightsFromNames(*parsed, weights);
  REQUIRE(w);
  auto f = RigFeatures(*parsed, *w);
  REQUIRE(f);
  return {
      {"lip_corner_angle", (*f)(0)}, {"lip_corner_extension", (*f)(1)}, {"dental_show", (*f)(2)}};
}

struct Reply {
  int status = 0;
  std::string content_type;
  std::string location;
  std::string text;
  json body;
};

Reply From(const httplib::Result& r) {
  REQUIRE(r);
  Reply out;
  out.status = r->status;
  out.content_type = r->get_header_value("Content-Type");
  out.location = r->get_header_value("Location");
  out.text = r->body;
  out.body = json::parse(r->body, nullptr, false);
  return out;
}

Reply PostJson(const std::string& path, const json& body) {
  return From(TheService().Client().Post(path.c_str(), body.dump(), "application/json"));
}
Reply PostBytes(const std::string& path, const std::string& bytes, const char* type) {
  return From(TheService().Client().Post(path.c_str(), bytes, type));
}
Reply GetPath(const std::string& path) { return From(TheService().Client().Get(path.c_str())); }
Reply DeletePath(const std::string& path) {
  return From(TheService().Client().Delete(path.c_str()));
}

// The first errors[].path of a problem body.
std::string FirstErrorPath(const Reply& r) {
  if (!r.body.is_object() || !r.body.contains("errors") || r.body["errors"].empty()) return "?";
  return r.body["errors"][0]["path"].get<std::string>();
}

bool IsProblem(const Reply& r, int status) {
  return r.status == status && r.content_type.rfind("application/problem+json", 0) == 0 &&
         r.body.is_object() && r.body.value("status", 0) == status;
}

// Scaled-units distance on the demo model (the default 4×4×4 sweep: ranges 24, 0.18, 0.24).
double MaxScaledError(const json& a, const json& b) {
  const double scale[3] = {24.0, 0.18, 0.24};
  const char* names[3] = {"lip_corner_angle", "lip_corner_extension", "dental_show"};
  double e = 0.0;
  for (int i = 0; i < 3; ++i) {
    e = std::max(e, std::abs(a[names[i]].get<double>() - b[names[i]].get<double>()) / scale[i]);
  }
  return e;
}

std::string Register(const json& rig) {
  Reply r = PostJson("/v1/rigs", rig);
  REQUIRE((r.status == 201 || r.status == 200));
  return r.body["id"].get<std::string>();
}

TEST_CASE("rig routes: register, re-register, get, list, delete", "[rig_routes]") {
  const json rig = SyntheticRig("crud");
  Reply created = PostJson("/v1/rigs", rig);
  INFO(created.text);
  REQUIRE(created.status == 201);
  const std::string id = created.body["id"].get<std::string>();
  // Issue 14: "rig_" + 60 hex digits of the SHA-256 of format + "\n" + compact JSON.
  CHECK(id.size() == 4 + 60);
  CHECK(id.rfind("rig_", 0) == 0);
  auto parsed = ParseCompactRig(rig.dump());
  REQUIRE(parsed);
  CHECK(id == *server::RigCache::RigId("json", WriteCompactRig(*parsed)));
  CHECK(created.location == "/v1/rigs/" + id);
  CHECK(created.body["name"] == "synthetic-crud");
  CHECK(created.body["format"] == "json");
  CHECK(created.body["blendshapes"].size() == 6);
  CHECK(created.body["source_names"]["mouthSmileLeft"] == "mouthSmile_L");
  CHECK_FALSE(created.body["source_names"].contains("jawOpen"));
  CHECK(created.body["up"] == json::array({0.0, 1.0, 0.0}));
  CHECK(MaxScaledError(created.body["neutral"], FeaturesAt(rig, {})) < 1e-12);

  // Identical content: 200 with the same rig, no Location.
  Reply again = PostJson("/v1/rigs", rig);
  CHECK(again.status == 200);
  CHECK(again.body == created.body);
  CHECK(again.location.empty());

  Reply got = GetPath("/v1/rigs/" + id);
  CHECK(got.status == 200);
  CHECK(got.body == created.body);

  Reply list = GetPath("/v1/rigs");
  REQUIRE(list.status == 200);
  bool listed = false;
  std::string previous;
  for (const json& r : list.body["rigs"]) {
    CHECK(r["id"].get<std::string>() > previous);  // sorted by id
    previous = r["id"].get<std::string>();
    if (r["id"] == id) {
      listed = true;
      CHECK(r["blendshape_count"] == 6);
      CHECK(r["format"] == "json");
      CHECK(r["name"] == "synthetic-crud");
    }
  }
  CHECK(listed);

  // A fresh cache over the same store (a restart) serves the same rig.
  RigCache fresh(TheService().store(), nullptr);
  auto reloaded = fresh.Get(id);
  REQUIRE(reloaded);
  CHECK((*reloaded)->neutral == TheService().rigs().Get(id).value()->neutral);
  CHECK(fresh.size() == 1);

  CHECK(TheService().metrics().Render().find("smiled_rigs_cached") != std::string::npos);

  CHECK(DeletePath("/v1/rigs/" + id).status == 204);
  CHECK(IsProblem(GetPath("/v1/rigs/" + id), 404));
  CHECK(IsProblem(DeletePath("/v1/rigs/" + id), 404));
  // Registering it again after the delete is a new registration.
  CHECK(PostJson("/v1/rigs", rig).status == 201);
}

TEST_CASE("rig routes: unknown rigs are 404 on every route", "[rig_routes]") {
  const json solve = {{"targets", json::array({FeaturesAt(SyntheticRig("x"), {})})}};
  for (const char* raw : {"rig_0000000000000000", "no-such", "bad%20id"}) {
    const std::string id = raw;
    INFO(id);
    CHECK(IsProblem(GetPath("/v1/rigs/" + id), 404));
    CHECK(IsProblem(DeletePath("/v1/rigs/" + id), 404));
    CHECK(IsProblem(PostJson("/v1/rigs/" + id + "/solve", solve), 404));
    CHECK(IsProblem(GetPath("/v1/rigs/" + id + "/smiles?level=High&count=1&seed=1"), 404));
  }
}

TEST_CASE("rig routes: malformed rigs are 422 naming the field", "[rig_routes]") {
  json missing = SyntheticRig("bad");
  missing["control_points"].erase("pupil_left");
  Reply r = PostJson("/v1/rigs", missing);
  INFO(r.text);
  CHECK(IsProblem(r, 422));
  CHECK(FirstErrorPath(r).find("pupil_left") != std::string::npos);

  json unknown = SyntheticRig("bad");
  unknown["bogus"] = 1;
  r = PostJson("/v1/rigs", unknown);
  CHECK(IsProblem(r, 422));
  CHECK(FirstErrorPath(r) == "bogus");

  json bad_delta = SyntheticRig("bad");
  bad_delta["blendshapes"][2]["deltas"]["lower_lip"] = json::array({0, "x", 0});
  r = PostJson("/v1/rigs", bad_delta);
  INFO(r.text);
  CHECK(IsProblem(r, 422));
  CHECK(FirstErrorPath(r).find("blendshapes[2]") != std::string::npos);

  json no_shapes = SyntheticRig("bad");
  no_shapes["blendshapes"] = json::array();
  CHECK(IsProblem(PostJson("/v1/rigs", no_shapes), 422));

  // Degenerate geometry (both pupils at one point): no neutral features.
  json degenerate = SyntheticRig("bad");
  degenerate["control_points"]["pupil_left"] = degenerate["control_points"]["pupil_right"];
  CHECK(IsProblem(PostJson("/v1/rigs", degenerate), 422));

  CHECK(IsProblem(PostBytes("/v1/rigs", "{not json", "application/json"), 400));
  CHECK(IsProblem(PostBytes("/v1/rigs", "[1,2]", "application/json"), 422));
  CHECK(IsProblem(PostBytes("/v1/rigs", "hello", "text/plain"), 415));
  // Landmark parameters belong to GLB uploads.
  CHECK(IsProblem(PostJson("/v1/rigs?upper_lip=3", SyntheticRig("bad")), 422));
}

TEST_CASE("rig routes: GLB uploads that are not rigs are 422", "[rig_routes]") {
  const std::string landmarks =
      "/v1/rigs?upper_lip=1&lower_lip=2&mouth_corner_left=3&pupil_left=0,0,0&pupil_right=1,0,0";
  std::string random(4096, '\0');
  std::uint64_t x = 88172645463325252ull;
  for (char& c : random) {
    x ^= x << 13;
    x ^= x >> 7;
    x ^= x << 17;
    c = static_cast<char>(x & 0xff);
  }
  Reply r = PostBytes(landmarks, random, "model/gltf-binary");
  INFO(r.text);
  CHECK(IsProblem(r, 422));

  // A GLB header that promises more than it has (truncated).
  std::string truncated("glTF\x02\x00\x00\x00\x00\x10\x00\x00\x40\x00\x00\x00JSON{\"asset\"", 28);
  r = PostBytes(landmarks, truncated, "model/gltf-binary");
  INFO(r.text);
  CHECK(IsProblem(r, 422));

  // Missing required landmarks, a bad landmark, unknown parameters.
  r = PostBytes("/v1/rigs?upper_lip=1", random, "model/gltf-binary");
  CHECK(IsProblem(r, 422));
  CHECK(r.body["errors"].size() == 4);
  r = PostBytes(landmarks + "&mouth_corner_right=node:", random, "model/gltf-binary");
  CHECK(IsProblem(r, 422));
  CHECK(FirstErrorPath(r) == "query.mouth_corner_right");
  CHECK(IsProblem(PostBytes(landmarks + "&eyes=2", random, "model/gltf-binary"), 422));
}

TEST_CASE("rig routes: solve reaches reachable targets exactly", "[rig_routes]") {
  const json rig = SyntheticRig("solve");
  const std::string id = Register(rig);
  const std::vector<std::vector<std::pair<std::string, double>>> truths = {
      {{"mouthSmileLeft", 0.6}, {"jawOpen", 0.2}},
      {{"mouthSmileLeft", 0.3}, {"mouthStretchLeft", 0.4}, {"jawOpen", 0.5}},
      {{"mouthFrownLeft", 0.7}},
      {}};
  json targets = json::array();
  for (const auto& t : truths) targets.push_back(FeaturesAt(rig, t));
  for (double regularization : {0.0, 0.001, 10.0}) {
    INFO("regularization " << regularization);
    Reply r = PostJson("/v1/rigs/" + id + "/solve",
                       {{"targets", targets}, {"options", {{"regularization", regularization}}}});
    INFO(r.text);
    REQUIRE(r.status == 200);
    REQUIRE(r.body["solutions"].size() == truths.size());
    for (std::size_t i = 0; i < truths.size(); ++i) {
      const json& s = r.body["solutions"][i];
      CHECK(s["reachable"] == true);
      CHECK(s["termination"] == "converged");
      CHECK(MaxScaledError(s["achieved"], targets[i]) <= 1e-6);
      CHECK(s["weights"].size() == 6);  // every blendshape of the rig
      // The weights reproduce the achieved features.
      std::vector<std::pair<std::string, double>> w;
      for (auto it = s["weights"].begin(); it != s["weights"].end(); ++it) {
        CHECK(it.value().get<double>() >= 0.0);
        CHECK(it.value().get<double>() <= 1.0);
        w.emplace_back(it.key(), it.value().get<double>());
      }
      CHECK(MaxScaledError(FeaturesAt(rig, w), s["achieved"]) <= 1e-9);
    }
  }

  // A subset with a tied pair; shapes outside the subset stay at 0.
  Reply sub = PostJson(
      "/v1/rigs/" + id + "/solve",
      {{"targets", json::array({FeaturesAt(rig, {{"mouthSmileLeft", 0.5}, {"jawOpen", 0.3}})})},
       {"options",
        {{"blendshapes", {"mouthSmileLeft", "mouthSmileRight", "jawOpen"}},
         {"symmetric", json::array({{"mouthSmileLeft", "mouthSmileRight"}})},
         {"max_iterations", 200}}}});
  INFO(sub.text);
  REQUIRE(sub.status == 200);
  const json& w = sub.body["solutions"][0]["weights"];
  CHECK(w["mouthSmileLeft"] == w["mouthSmileRight"]);
  CHECK(w["mouthFrownLeft"] == 0.0);
  CHECK(w["mouthStretchLeft"] == 0.0);

  // The inline form answers the same.
  Reply direct = PostJson("/v1/rigs/" + id + "/solve", {{"targets", targets}});
  Reply in_line = PostJson("/v1/solve", {{"rig", rig}, {"targets", targets}});
  CHECK(in_line.status == 200);
  CHECK(in_line.body == direct.body);
}

TEST_CASE("rig routes: unreachable targets report the closest point", "[rig_routes]") {
  const std::string id = Register(SyntheticRig("far"));
  Reply r = PostJson(
      "/v1/rigs/" + id + "/solve",
      {{"targets",
        json::array(
            {{{"lip_corner_angle", 80.0}, {"lip_corner_extension", 1.5}, {"dental_show", 0.9}}})}});
  INFO(r.text);
  REQUIRE(r.status == 200);
  const json& s = r.body["solutions"][0];
  CHECK(s["reachable"] == false);
  CHECK(s["residual"].get<double>() > 1.0);
  CHECK(s["termination"] != "converged");
}

TEST_CASE("rig routes: invalid solve requests are 422 naming the field", "[rig_routes]") {
  const json rig = SyntheticRig("invalid");
  const std::string id = Register(rig);
  const std::string path = "/v1/rigs/" + id + "/solve";
  const json target = FeaturesAt(rig, {});
  auto first_error = [&](const json& body) {
    Reply r = PostJson(path, body);
    INFO(r.text);
    CHECK(IsProblem(r, 422));
    return FirstErrorPath(r);
  };
  CHECK(first_error(
            {{"targets", {target}},
             {"options", {{"blendshapes", {"jawOpen", "mouthSmileLeft", "eyeBlinkLeft"}}}}}) ==
        "options.blendshapes[2]");
  CHECK(first_error({{"targets", {target}},
                     {"options", {{"symmetric", json::array({{"mouthSmileLeft", "nope"}})}}}}) ==
        "options.symmetric[0][1]");
  CHECK(first_error({{"targets", {target}}, {"options", {{"w0", {{"nope", 0.5}}}}}}) ==
        "options.w0.nope");
  CHECK(first_error({{"targets", {target}}, {"options", {{"max_iterations", 0}}}}) ==
        "options.max_iterations");
  CHECK(first_error({{"targets", {target}}, {"options", {{"max_iterations", 1001}}}}) ==
        "options.max_iterations");
  CHECK(first_error({{"targets", {target}}, {"options", {{"regularization", -1}}}}) ==
        "options.regularization");
  CHECK(first_error({{"targets", {target}}, {"options", {{"speed", 1}}}}) == "options.speed");
  CHECK(first_error({{"targets", json::array()}}) == "targets");
  CHECK(first_error(json::object()) == "targets");
  json extra = target;
  extra["smile"] = 1;
  CHECK(first_error({{"targets", {target, extra}}}) == "targets[1].smile");
  json missing = target;
  missing.erase("dental_show");
  CHECK(first_error({{"targets", {missing}}}) == "targets[0].dental_show");
  json too_many = {{"targets", json::array()}};
  for (int i = 0; i < 1001; ++i) too_many["targets"].push_back(target);
  CHECK(first_error(too_many) == "targets");
  CHECK(first_error({{"targets", {target}}, {"extra", true}}) == "extra");
  // Lengths far beyond any face: a 422, not a 200 whose residual is null (its square
  // overflows past about 1e153).
  for (const char* feature : {"lip_corner_extension", "dental_show"}) {
    for (const double huge : {1e155, 1e308, 1e6 * (1 + 1e-12)}) {
      json big = target;
      big[feature] = huge;
      INFO(feature << " = " << huge);
      CHECK(first_error({{"targets", {target, big}}}) == std::string("targets[1].") + feature);
    }
    json at_limit = target;
    at_limit[feature] = 1e6;  // the limit itself is accepted (and simply unreachable)
    Reply r = PostJson(path, {{"targets", {at_limit}}});
    INFO(r.text);
    CHECK(r.status == 200);
  }
  json side = target;
  side["left"] = {{"lip_corner_extension", 1e155}};
  CHECK(first_error({{"targets", {side}}}) == "targets[0].left.lip_corner_extension");
  // One limit, one message: the point's lengths and a side's extension.
  auto first_message = [&](const json& body) {
    Reply r = PostJson(path, body);
    INFO(r.text);
    REQUIRE(IsProblem(r, 422));
    return r.body["errors"][0]["message"].get<std::string>();
  };
  const std::string limit = "must be a number in [0, 1000000]";
  CHECK(first_message({{"targets", {side}}}) == limit);
  for (const char* feature : {"lip_corner_extension", "dental_show"}) {
    json big = target;
    big[feature] = 2e6;
    CHECK(first_message({{"targets", {big}}}) == limit);
  }
  CHECK(IsProblem(PostBytes(path, "{", "application/json"), 400));
  CHECK(IsProblem(PostBytes(path, "{}", "text/plain"), 415));

  // Inline: the rig is checked with its own field prefix.
  json broken = rig;
  broken["control_points"].erase("upper_lip");
  Reply r = PostJson("/v1/solve", {{"rig", broken}, {"targets", {target}}});
  CHECK(IsProblem(r, 422));
  CHECK(FirstErrorPath(r).rfind("rig.", 0) == 0);
  CHECK(IsProblem(PostJson("/v1/solve", {{"targets", {target}}}), 422));
}

TEST_CASE("rig routes: rig smiles are deterministic for a seed", "[rig_routes]") {
  const std::string id = Register(SyntheticRig("smiles"));
  const std::string path = "/v1/rigs/" + id + "/smiles?level=High&count=5&seed=7";
  Reply a = GetPath(path);
  INFO(a.text);
  REQUIRE(a.status == 200);
  CHECK(a.body["rig"] == id);
  CHECK(a.body["seed"] == 7);
  CHECK(a.body["level"] == "High");
  CHECK(a.body["model_version"].is_number_integer());
  CHECK(a.body["params"].contains("r"));
  REQUIRE(a.body["smiles"].size() == 5);
  for (const json& s : a.body["smiles"]) {
    CHECK(s["weights"].size() == 6);
    CHECK(s.contains("point"));
    CHECK(s.contains("achieved"));
    CHECK(s["residual"].get<double>() >= 0.0);
    if (s["reachable"] == true) CHECK(MaxScaledError(s["achieved"], s["point"]) <= 1e-6);
  }
  // Same seed: byte-identical, also once the rig is no longer cached and from a pinned
  // model version.
  CHECK(GetPath(path).text == a.text);
  RigCache fresh(TheService().store(), nullptr);
  REQUIRE(fresh.Get(id));
  const std::string pinned =
      path + "&model_version=" + std::to_string(a.body["model_version"].get<int>());
  CHECK(GetPath(pinned).text == a.text);
  // Another seed: other points.
  CHECK(GetPath("/v1/rigs/" + id + "/smiles?level=High&count=5&seed=8").text != a.text);
  // Seed chosen by the server is returned.
  Reply chosen = GetPath("/v1/rigs/" + id + "/smiles?level=High");
  REQUIRE(chosen.status == 200);
  CHECK(chosen.body["seed"].is_number_unsigned());
  CHECK(chosen.body["smiles"].size() == 1);

  // Solve options through the query.
  Reply sub = GetPath("/v1/rigs/" + id +
                      "/smiles?level=High&count=3&seed=1&blendshapes=mouthSmileLeft,"
                      "mouthSmileRight,jawOpen&symmetric=mouthSmileLeft~mouthSmileRight"
                      "&regularization=0.01&max_iterations=100");
  INFO(sub.text);
  REQUIRE(sub.status == 200);
  for (const json& s : sub.body["smiles"]) {
    CHECK(s["weights"]["mouthSmileLeft"] == s["weights"]["mouthSmileRight"]);
    CHECK(s["weights"]["mouthFrownLeft"] == 0.0);
  }

  // Errors.
  CHECK(IsProblem(GetPath("/v1/rigs/" + id + "/smiles"), 422));                 // no level
  CHECK(IsProblem(GetPath("/v1/rigs/" + id + "/smiles?level=Ecstatic"), 422));  // unknown
  CHECK(IsProblem(GetPath("/v1/rigs/" + id + "/smiles?level=High&count=0"), 422));
  CHECK(IsProblem(GetPath("/v1/rigs/" + id + "/smiles?level=High&count=1001"), 422));
  CHECK(IsProblem(GetPath("/v1/rigs/" + id + "/smiles?level=High&seed=-1"), 422));
  CHECK(IsProblem(GetPath("/v1/rigs/" + id + "/smiles?level=High&frobnicate=1"), 422));
  CHECK(IsProblem(GetPath("/v1/rigs/" + id + "/smiles?level=High&max_iterations=0"), 422));
  CHECK(IsProblem(GetPath("/v1/rigs/" + id + "/smiles?level=High&regularization=-1"), 422));
  CHECK(IsProblem(GetPath("/v1/rigs/" + id + "/smiles?level=High&model_version=999"), 404));
  Reply unknown = GetPath("/v1/rigs/" + id + "/smiles?level=High&blendshapes=jawOpen,nope");
  CHECK(IsProblem(unknown, 422));
  CHECK(FirstErrorPath(unknown) == "query.blendshapes");
  CHECK(IsProblem(GetPath("/v1/rigs/" + id + "/smiles?level=High&symmetric=jawOpen"), 422));
  // Names of a pair the rig lacks: one error each (they were also reported as names of the
  // default shape set the pair's names join).
  for (const std::string pair : {"nope~other", "nope~jawOpen"}) {
    Reply r = GetPath("/v1/rigs/" + id + "/smiles?level=High&symmetric=" + pair);
    INFO(r.text);
    REQUIRE(IsProblem(r, 422));
    const std::size_t lacking = pair == "nope~other" ? 2 : 1;
    REQUIRE(r.body["errors"].size() == lacking);
    for (const json& e : r.body["errors"]) {
      CHECK(e["path"] == "query.symmetric");
      CHECK(e["message"].get<std::string>().find("is not a blendshape of this rig") !=
            std::string::npos);
    }
  }
}

}  // namespace

TEST_CASE("rig ids: SHA-256 through libcrypto (issue 14)", "[rig_routes]") {
  CHECK(*server::Sha256Hex("abc") ==
        "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  CHECK(*server::Sha256Hex("") ==
        "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  CHECK(*server::RigCache::RigId("json", "{}") != *server::RigCache::RigId("glb", "{}"));
  CHECK(server::RigCache::LegacyRigId("json", "{}").size() == 4 + 16);
}

TEST_CASE("rig ids: a rig stored under its old FNV id keeps answering (issue 14)", "[rig_routes]") {
  const json rig = SyntheticRig("legacy");
  auto parsed = ParseCompactRig(rig.dump());
  REQUIRE(parsed);
  parsed->name = "synthetic-legacy";
  const std::string text = WriteCompactRig(*parsed);
  const std::string old_id = server::RigCache::LegacyRigId("json", text);
  REQUIRE(TheService().store().PutRig({old_id, "synthetic-legacy", "json", text, ""}));

  Reply got = GetPath("/v1/rigs/" + old_id);
  INFO(got.text);
  CHECK(got.status == 200);
  CHECK(got.body["id"] == old_id);
  const json target = FeaturesAt(rig, {{"mouthSmileLeft", 0.5}});
  CHECK(PostJson("/v1/rigs/" + old_id + "/solve", {{"targets", {target}}}).status == 200);
  // Uploading the same content finds it under its old id (200, not a second rig).
  Reply again = PostJson("/v1/rigs", rig);
  INFO(again.text);
  CHECK(again.status == 200);
  CHECK(again.body["id"] == old_id);
  CHECK(DeletePath("/v1/rigs/" + old_id).status == 204);
  CHECK(IsProblem(GetPath("/v1/rigs/" + old_id), 404));
  // Then a new upload gets the SHA-256 id.
  Reply fresh = PostJson("/v1/rigs", rig);
  CHECK(fresh.status == 201);
  CHECK(fresh.body["id"].get<std::string>().size() == 4 + 60);
  CHECK(DeletePath("/v1/rigs/" + fresh.body["id"].get<std::string>()).status == 204);
}

TEST_CASE("rig routes: an upload racing DELETEs of its content is never a 404 (issue 14)",
          "[rig_routes]") {
  const json rig = SyntheticRig("race");
  const std::string id = Register(rig);
  std::atomic<bool> stop{false};
  std::thread deleter([&] {
    httplib::Client c = TheService().Client();
    while (!stop.load()) (void)c.Delete(("/v1/rigs/" + id).c_str());
  });
  int bad = 0;
  std::string last;
  httplib::Client c = TheService().Client();
  for (int i = 0; i < 200; ++i) {
    auto r = c.Post("/v1/rigs", rig.dump(), "application/json");
    if (!r || (r->status != 200 && r->status != 201)) {
      ++bad;
      last = r ? std::to_string(r->status) + " " + r->body : "no answer";
    }
  }
  stop = true;
  deleter.join();
  INFO(last);
  CHECK(bad == 0);
}

TEST_CASE("store: FindOrPutRig creates or finds in one transaction (issue 14)", "[rig_routes]") {
  auto& store = TheService().store();
  const server::storage::Rig record{"rig_findorput", "n", "json", "{\"a\":1}", ""};
  auto first = store.FindOrPutRig(record);
  REQUIRE(first);
  CHECK(first->created);
  CHECK(first->rig.data == record.data);
  CHECK_FALSE(first->rig.created_at.empty());
  server::storage::Rig other = record;
  other.data = "{\"a\":2}";
  auto second = store.FindOrPutRig(other);
  REQUIRE(second);
  CHECK_FALSE(second->created);
  CHECK(second->rig.data == record.data);  // kept unchanged
  CHECK(second->rig.created_at == first->rig.created_at);
  CHECK(store.DeleteRig("rig_findorput").ok());
  CHECK_FALSE(store.FindOrPutRig({"", "n", "json", "{}", ""}));
}

TEST_CASE("query parameters: repeats refused even with equal values (issue 14)", "[rig_routes]") {
  server::HttpRequest req;
  req.query = {{"model_version", "1"}};  // what the edge keeps of a verbatim repeat
  req.query_text = "model_version=1&model_version=1";
  Status s = server::CheckQuery(req, {"model_version"});
  CHECK(s.code() == StatusCode::kInvalidArgument);
  CHECK(s.field() == "query.model_version");
  req.query_text = "model_version=1&model%5Fversion=1";
  CHECK_FALSE(server::CheckQuery(req, {"model_version"}).ok());
  req.query_text = "model_version=1";
  CHECK(server::CheckQuery(req, {"model_version"}).ok());
  CHECK(server::QueryNames("a=1&&b&c+d=%41&a=") == std::vector<std::string>{"a", "b", "c d", "a"});

  const std::string id = Register(SyntheticRig("repeats"));
  Reply r = GetPath("/v1/rigs/" + id + "/smiles?level=High&seed=1&model_version=1&model_version=1");
  INFO(r.text);
  CHECK(IsProblem(r, 422));
  CHECK(FirstErrorPath(r) == "query.model_version");
  CHECK(IsProblem(GetPath("/v1/rigs/" + id + "?x=1&x=1"), 422));
}

TEST_CASE("model versions: one parser with the contract's maximum (issue 14)", "[rig_routes]") {
  CHECK(*server::ParseModelVersion("1", "f") == 1);
  CHECK(*server::ParseModelVersion("2147483647", "f") == 2147483647);
  for (const char* bad : {"", "0", "-1", "+1", "2147483648", "9223372036854775807",
                          "99999999999999999999", "1e3", " 1", "0x1"}) {
    INFO(bad);
    auto v = server::ParseModelVersion(bad, "query.model_version");
    REQUIRE_FALSE(v);
    CHECK(v.error().field() == "query.model_version");
  }
  const std::string id = Register(SyntheticRig("versions"));
  // Both forms: 422 above 2^31-1, 404 below it for an unknown version.
  Reply q = GetPath("/v1/rigs/" + id + "/smiles?level=High&seed=1&model_version=2147483648");
  CHECK(IsProblem(q, 422));
  CHECK(FirstErrorPath(q) == "query.model_version");
  CHECK(IsProblem(GetPath("/v1/rigs/" + id + "/smiles?level=High&seed=1&model_version=2147483647"),
                  404));
  Reply p = GetPath("/v1/model/versions/2147483648");
  CHECK(IsProblem(p, 422));
  CHECK(FirstErrorPath(p) == "path.v");
  CHECK(IsProblem(GetPath("/v1/model/versions/2147483647"), 404));
}

TEST_CASE("rig smiles without a seed take it from the injected source (issue 14)", "[rig_routes]") {
  const std::string id = Register(SyntheticRig("seeds"));
  Reply a = GetPath("/v1/rigs/" + id + "/smiles?level=High&count=1");
  Reply b = GetPath("/v1/rigs/" + id + "/smiles?level=High&count=1");
  REQUIRE(a.status == 200);
  REQUIRE(b.status == 200);
  // The test service's source counts 1, 2, 3, ...: consecutive requests, consecutive seeds.
  CHECK(b.body["seed"].get<std::uint64_t>() == a.body["seed"].get<std::uint64_t>() + 1);
  const server::SeedSource real = server::RandomSeedSource();
  for (int i = 0; i < 100; ++i) CHECK(real() < (std::uint64_t{1} << 53));
}

namespace {

TEST_CASE("solve targets: per-side overrides parsed and checked, each error naming its field",
          "[rig_routes]") {
  const json base = {
      {"lip_corner_angle", 8.0}, {"lip_corner_extension", 0.46}, {"dental_show", 0.08}};
  auto parse = [](const json& targets, rig_api::Errors* errors) {
    std::vector<SideTargets> sides;
    auto points = rig_api::ParseTargets(json{{"targets", targets}}, errors, &sides);
    REQUIRE(points.size() == sides.size());
    return sides;
  };
  {
    rig_api::Errors errors;
    json a = base, b = base;
    b["right"] = {{"lip_corner_angle", 12.0}};
    b["left"] = {{"lip_corner_extension", 0.5}};
    const auto sides = parse(json::array({a, b}), &errors);
    REQUIRE(errors.empty());
    REQUIRE(sides.size() == 2);
    CHECK(!sides[0].left);
    CHECK(!sides[0].right);
    REQUIRE(sides[1].right);
    CHECK(sides[1].right->lip_corner_angle == 12.0);
    CHECK(sides[1].right->lip_corner_extension == 0.46);  // taken from the target
    REQUIRE(sides[1].left);
    CHECK(sides[1].left->lip_corner_angle == 8.0);
    CHECK(sides[1].left->lip_corner_extension == 0.5);
  }
  auto first_path = [&](const json& target) {
    rig_api::Errors errors;
    parse(json::array({base, target}), &errors);
    REQUIRE(!errors.empty());
    const HttpResponse reply = errors.Reply("request");
    CHECK(reply.status == 422);
    return json::parse(reply.body)["errors"][0]["path"].get<std::string>();
  };
  json t = base;
  t["right"] = {{"dental_show", 0.1}};
  CHECK(first_path(t) == "targets[1].right.dental_show");
  t["right"] = {{"colour", 1}};
  CHECK(first_path(t) == "targets[1].right.colour");
  t["right"] = {{"lip_corner_angle", 181}};
  CHECK(first_path(t) == "targets[1].right.lip_corner_angle");
  t["right"] = {{"lip_corner_extension", -0.1}};
  CHECK(first_path(t) == "targets[1].right.lip_corner_extension");
  t["right"] = "up";
  CHECK(first_path(t) == "targets[1].right");
  t = base;
  t["left"] = {{"lip_corner_angle", "8"}};
  CHECK(first_path(t) == "targets[1].left.lip_corner_angle");
  t = base;
  t["middle"] = {{"lip_corner_angle", 8}};
  CHECK(first_path(t) == "targets[1].middle");  // unknown members as before

  // A right override needs a right corner and the default (both-corner) solve.
  auto rig = CompactRigFromJson(SyntheticRig("sides"));
  REQUIRE(rig);
  std::vector<SideTargets> sides(3);
  sides[1].right = CornerTarget{12.0, 0.46};
  sides[2].left = CornerTarget{3.0, 0.4};
  {
    rig_api::Errors errors;
    rig_api::CheckSideTargets(*rig, false, sides, &errors);
    CHECK(errors.empty());
    rig_api::CheckSideTargets(*rig, true, sides, &errors);
    const json body = json::parse(errors.Reply("request").body);
    REQUIRE(body["errors"].size() == 1);
    CHECK(body["errors"][0]["path"] == "targets[1].right");
  }
  json left_only = SyntheticRig("sides-left");
  left_only["control_points"].erase("mouth_corner_right");
  json kept = json::array();
  for (json b : left_only["blendshapes"]) {
    b["deltas"].erase("mouth_corner_right");
    if (!b["deltas"].empty()) kept.push_back(b);
  }
  left_only["blendshapes"] = kept;
  auto left_rig = CompactRigFromJson(left_only);
  REQUIRE(left_rig);
  rig_api::Errors errors;
  rig_api::CheckSideTargets(*left_rig, false, sides, &errors);
  const json body = json::parse(errors.Reply("request").body);
  REQUIRE(body["errors"].size() == 1);
  CHECK(body["errors"][0]["path"] == "targets[1].right");
  CHECK(body["errors"][0]["message"].get<std::string>().find("no mouth_corner_right") !=
        std::string::npos);
}

}  // namespace
