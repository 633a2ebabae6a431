// tests/server/facecap_routes_test.cpp — the rig routes (issue 7) with the shared facecap
// rig ($SMILED_RIGS_DIR: facecap.rig.json, facecap.glb, facecap.landmarks.json), through
// an in-process server: both upload forms read the README's cross-check values, the solve
// meets reachable targets, rig smiles work at every level. CTest skips this file when the
// shared rigs are absent (tests/run-needing-rigs.sh).
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <map>
#include <memory>
#include <span>
#include <sstream>
#include <string>
#include <thread>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "../core/glb_test_reader.h"
#include "smiled/rig_io.h"

// After the Eigen-using headers: it includes httplib.h, which pulls in <resolv.h>, whose
// `_res` macro breaks Eigen's declarations.
#include "route_test_service.h"

namespace {

using nlohmann::json;
using namespace smiled;
using namespace smiled::server;

std::string RigsDir() {
  const char* dir = std::getenv("SMILED_RIGS_DIR");
  return dir != nullptr ? dir : "../shared/rigs";
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  REQUIRE(in.good());
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// The demo service (tests/server/route_test_service.h): seeded store, trained model, rig
// cache, server with the API routes; one per test binary.
test::RouteTestService& TheService() {
  static test::RouteTestService service(
      {.dir_template = "smiled-facecap-XXXXXX", .read_timeout_s = 120});
  return service;
}

struct Reply {
  int status = 0;
  std::string text;
  json body;
};

Reply From(const httplib::Result& r) {
  REQUIRE(r);
  return {r->status, r->body, json::parse(r->body, nullptr, false)};
}

Reply Post(const std::string& path, const std::string& body, const char* type) {
  return From(TheService().Client().Post(path.c_str(), body, type));
}
Reply GetPath(const std::string& path) { return From(TheService().Client().Get(path.c_str())); }

std::string Num(double v) {
  std::ostringstream s;
  s.precision(17);
  s << v;
  return s.str();
}

// The landmark query of the README: vertex indices, pupils as the fixed points of
// facecap.landmarks.json mapped into the glTF world frame (rig_to_gltf_scene), or as the
// eyeball pivot nodes.
std::string GlbQuery(bool pupils_as_nodes) {
  const json lm = json::parse(ReadFile(RigsDir() + "/facecap.landmarks.json"));
  std::string q =
      "/v1/rigs?name=facecap-glb&mesh=2&upper_lip=1453&lower_lip=1095"
      "&mouth_corner_left=1538&mouth_corner_right=1427";
  for (const char* eye : {"pupil_left", "pupil_right"}) {
    q += std::string("&") + eye + "=";
    if (pupils_as_nodes) {
      q += "node:" + lm["landmarks"][eye]["gltf_pivot_node"].get<std::string>();
      continue;
    }
    const json& m = lm["frame"]["rig_to_gltf_scene_matrix_row_major"];
    const json& p = lm["landmarks"][eye]["point"];
    for (std::size_t r = 0; r < 3; ++r) {
      double v = m[r][3].get<double>();
      for (std::size_t c = 0; c < 3; ++c) v += m[r][c].get<double>() * p[c].get<double>();
      q += (r == 0 ? "" : ",") + Num(v);
    }
  }
  return q;
}

double F(const json& features, const char* name) { return features[name].get<double>(); }

TEST_CASE("facecap routes: compact JSON rig reads the cross-check values", "[facecap]") {
  Reply r = Post("/v1/rigs", ReadFile(RigsDir() + "/facecap.rig.json"), "application/json");
  INFO(r.text.substr(0, 2000));
  REQUIRE((r.status == 201 || r.status == 200));
  CHECK(r.body["blendshapes"].size() == 52);
  CHECK(r.body["format"] == "json");
  CHECK(r.body["name"] == "facecap");
  CHECK(r.body["source_names"]["mouthSmileLeft"] == "mouthSmile_L");
  const json& n = r.body["neutral"];
  CHECK(std::abs(F(n, "lip_corner_angle") - -1.66) <= 0.005);
  CHECK(std::abs(F(n, "lip_corner_extension") - 0.3525) <= 0.00005);
  CHECK(std::abs(F(n, "dental_show") - 0.0027) <= 0.00005);
  const std::string id = r.body["id"].get<std::string>();

  // Reachable targets (the README's rows) are met to 1e-6 in scaled units.
  const json targets = json::array(
      {{{"lip_corner_angle", 6.08}, {"lip_corner_extension", 0.4854}, {"dental_show", 0.0021}},
       {{"lip_corner_angle", 11.38}, {"lip_corner_extension", 0.4667}, {"dental_show", 0.2004}},
       {{"lip_corner_angle", 8.0}, {"lip_corner_extension", 0.46}, {"dental_show", 0.08}}});
  Reply s =
      Post("/v1/rigs/" + id + "/solve", json{{"targets", targets}}.dump(), "application/json");
  INFO(s.text.substr(0, 2000));
  REQUIRE(s.status == 200);
  const double scale[3] = {24.0, 0.18, 0.24};
  const char* names[3] = {"lip_corner_angle", "lip_corner_extension", "dental_show"};
  for (std::size_t i = 0; i < targets.size(); ++i) {
    const json& sol = s.body["solutions"][i];
    CHECK(sol["reachable"] == true);
    CHECK(sol["weights"].size() == 52);
    for (int k = 0; k < 3; ++k) {
      CHECK(std::abs(F(sol["achieved"], names[k]) - F(targets[i], names[k])) / scale[k] <= 1e-6);
    }
  }

  // Rig smiles at every level of the model; timed (the runtime call of a game).
  Reply model = GetPath("/v1/model");
  REQUIRE(model.status == 200);
  for (const json& bin : model.body["bins"]) {
    const std::string level = bin["label"].get<std::string>();
    const auto t0 = std::chrono::steady_clock::now();
    Reply sm = GetPath("/v1/rigs/" + id + "/smiles?level=" + level + "&count=10&seed=3");
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    INFO(level << ": " << sm.text.substr(0, 500));
    REQUIRE(sm.status == 200);
    CHECK(sm.body["smiles"].size() == 10);
    int reachable = 0;
    for (const json& one : sm.body["smiles"]) reachable += one["reachable"] == true ? 1 : 0;
    WARN("facecap rig smiles " << level << " count=10: " << ms << " ms, " << reachable
                               << "/10 reachable");
    CHECK(GetPath("/v1/rigs/" + id + "/smiles?level=" + level + "&count=10&seed=3").text ==
          sm.text);
  }
}

TEST_CASE("facecap routes: GLB upload (meshopt) reads the world-frame values", "[facecap]") {
  const std::string glb = ReadFile(RigsDir() + "/facecap.glb");
  Reply r = Post(GlbQuery(false), glb, "model/gltf-binary");
  INFO(r.text.substr(0, 2000));
  REQUIRE((r.status == 201 || r.status == 200));
  CHECK(r.body["format"] == "glb");
  CHECK(r.body["name"] == "facecap-glb");
  CHECK(r.body["blendshapes"].size() == 52);
  CHECK(r.body["source_names"]["mouthSmileLeft"] == "mouthSmile_L");
  const json& n = r.body["neutral"];
  CHECK(std::abs(F(n, "lip_corner_angle") - -2.335) <= 0.0005);
  CHECK(std::abs(F(n, "lip_corner_extension") - 0.35260) <= 0.000005);
  CHECK(std::abs(F(n, "dental_show") - 0.002679) <= 0.0000005);
  const std::string id = r.body["id"].get<std::string>();

  // Same file, same landmarks: the same rig (200).
  Reply again = Post(GlbQuery(false), glb, "model/gltf-binary");
  CHECK(again.status == 200);
  CHECK(again.body["id"] == id);

  // The stored form is compact JSON: a reload needs no GLB and answers the same.
  Reply got = GetPath("/v1/rigs/" + id);
  CHECK(got.body == r.body);

  // Pupils as the eyeball pivot nodes: the same pupil line, so nearly the same features.
  Reply nodes = Post(GlbQuery(true), glb, "model/gltf-binary");
  INFO(nodes.text.substr(0, 2000));
  REQUIRE((nodes.status == 201 || nodes.status == 200));
  CHECK(nodes.body["id"] != id);
  CHECK(std::abs(F(nodes.body["neutral"], "lip_corner_angle") - -2.335) <= 0.01);

  // A truncated copy of the real file is a 422, not a crash.
  Reply cut = Post(GlbQuery(false), glb.substr(0, glb.size() / 2), "model/gltf-binary");
  CHECK(cut.status == 422);
  // An unknown node name.
  std::string q = GlbQuery(false);
  q = q.substr(0, q.find("&pupil_left=")) + "&pupil_left=node:nobody&pupil_right=1,0,0";
  Reply nobody = Post(q, glb, "model/gltf-binary");
  CHECK(nobody.status == 422);
  CHECK(nobody.body["errors"][0]["path"] == "query.pupil_left");

  Reply sm = GetPath("/v1/rigs/" + id + "/smiles?level=High&count=10&seed=11");
  REQUIRE(sm.status == 200);
  CHECK(sm.body["smiles"].size() == 10);
}

TEST_CASE("facecap routes: animations as a GLB hold the JSON clips", "[facecap]") {
  const std::string glb = ReadFile(RigsDir() + "/facecap.glb");
  Reply r = Post(GlbQuery(false), glb, "model/gltf-binary");
  REQUIRE((r.status == 201 || r.status == 200));
  const std::string id = r.body["id"].get<std::string>();
  const json& source = r.body["source_names"];
  const std::string query = "/v1/rigs/" + id + "/animations?level=High&count=2&seed=7";
  Reply clips = GetPath(query);
  REQUIRE(clips.status == 200);
  auto got = TheService().Client().Get((query + "&format=gltf").c_str());
  REQUIRE(got);
  REQUIRE(got->status == 200);
  CHECK(got->get_header_value("Content-Type") == "model/gltf-binary");
  const std::span<const std::uint8_t> bytes(reinterpret_cast<const std::uint8_t*>(got->body.data()),
                                            got->body.size());

  // Our reader decodes the asset as uploaded; the test reader finds one animation per clip.
  auto prim = ReadGltfPrimitive(bytes, 2, 0);
  REQUIRE(prim);
  REQUIRE(prim->target_names.size() == 52);
  const test::TestGlb g = test::ReadTestGlb(bytes);
  const std::size_t targets = prim->target_names.size();
  std::size_t found = 0;
  for (std::size_t c = 0; c < clips.body["clips"].size(); ++c) {
    const json& clip = clips.body["clips"][c];
    const std::string name = "smile High " + std::to_string(c);
    for (const json& anim : g.doc["animations"]) {
      if (anim["name"] != name) continue;
      ++found;
      REQUIRE(anim["channels"].size() == 1);
      CHECK(anim["channels"][0]["target"] == json{{"node", 2}, {"path", "weights"}});
      const json& sampler = anim["samplers"][0];
      CHECK(sampler["interpolation"] == "LINEAR");
      const auto times = test::ReadTestFloats(g, sampler["input"].get<std::size_t>());
      const auto w = test::ReadTestFloats(g, sampler["output"].get<std::size_t>());
      REQUIRE(times.size() == clip["times"].size());
      REQUIRE(w.size() == times.size() * targets);
      for (std::size_t k = 0; k < times.size(); ++k) {
        CHECK(times[k] == static_cast<float>(clip["times"][k].get<double>()));
      }
      for (std::size_t t = 0; t < targets; ++t) {
        // The target's ARKit name: the rig's source_names map name -> file name for the
        // names that differ; the others are the file's.
        std::string arkit = prim->target_names[t];
        for (const auto& [k, v] : source.items()) {
          if (v == prim->target_names[t]) arkit = k;
        }
        const json* curve = clip["weights"].contains(arkit) ? &clip["weights"][arkit] : nullptr;
        for (std::size_t k = 0; k < times.size(); ++k) {
          const float want = curve ? static_cast<float>((*curve)[k].get<double>()) : 0.0f;
          CHECK(w[k * targets + t] == want);
        }
      }
    }
  }
  CHECK(found == 2);
  // Same seed, same bytes.
  auto again = TheService().Client().Get((query + "&format=gltf").c_str());
  REQUIRE(again);
  CHECK(again->body == got->body);
}

}  // namespace

namespace {

// A probe found 2 false 409s ("registered before its GLB was kept") in 144 format=gltf
// calls racing a delete and re-register. Two causes: the rig row and its GLB were two
// transactions, and a call that found the rig just before a delete then found no GLB.
// Every answer must be the rig's GLB (200) or "no such rig" (404).
TEST_CASE("facecap routes: a GLB rig is never served without its GLB (delete/register race)",
          "[facecap]") {
  const std::string glb = ReadFile(RigsDir() + "/facecap.glb");
  Reply r = Post(GlbQuery(false), glb, "model/gltf-binary");
  REQUIRE((r.status == 201 || r.status == 200));
  const std::string id = r.body["id"].get<std::string>();
  const std::string query =
      "/v1/rigs/" + id + "/animations?level=High&count=1&seed=1&fps=10&format=gltf";
  std::atomic<bool> done{false};
  std::atomic<int> registered{0}, bad_after_register{0};
  std::thread writer([&] {
    auto c = TheService().Client();
    for (int i = 0; i < 25; ++i) {
      c.Delete(("/v1/rigs/" + id).c_str());
      auto res = c.Post(GlbQuery(false).c_str(), glb, "model/gltf-binary");
      if (res && res->status == 201) ++registered;
      // Registered: its GLB is there at once.
      auto now = c.Get(query.c_str());
      if (!now || now->status != 200) ++bad_after_register;
    }
    done = true;
  });
  std::map<int, int> statuses;
  std::string conflict;
  auto c = TheService().Client();
  while (!done) {
    auto res = c.Get(query.c_str());
    ++statuses[res ? res->status : -1];
    if (res && res->status != 200 && res->status != 404) conflict = res->body;
  }
  writer.join();
  CHECK(registered == 25);
  CHECK(bad_after_register == 0);
  INFO(conflict);
  for (const auto& [status, n] : statuses) {
    CAPTURE(status, n);
    CHECK((status == 200 || status == 404));
  }
}

}  // namespace
