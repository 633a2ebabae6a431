// tests/core/gltf_write_test.cpp — smile clips appended to a GLB (smiled/gltf_write.h), on
// a small GLB built here from the glTF 2.0 specification: read back with the independent
// test reader (glb_test_reader.h) and with core's own reader (the asset is intact).
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "glb_test_reader.h"
#include "smiled/animation.h"
#include "smiled/gltf_write.h"
#include "smiled/rig_io.h"

namespace {

using nlohmann::json;
using namespace smiled;

void PutU32(std::vector<std::uint8_t>* out, std::uint32_t v) {
  const std::uint8_t b[4] = {static_cast<std::uint8_t>(v), static_cast<std::uint8_t>(v >> 8),
                             static_cast<std::uint8_t>(v >> 16),
                             static_cast<std::uint8_t>(v >> 24)};
  out->insert(out->end(), b, b + 4);
}

// A GLB of `doc` and `bin` (each chunk padded to 4 bytes: JSON with spaces, BIN with 0).
std::vector<std::uint8_t> MakeGlb(const json& doc, std::vector<std::uint8_t> bin) {
  std::string text = doc.dump();
  text.resize((text.size() + 3) & ~std::size_t{3}, ' ');
  bin.resize((bin.size() + 3) & ~std::size_t{3}, 0);
  std::vector<std::uint8_t> out;
  PutU32(&out, 0x46546C67);
  PutU32(&out, 2);
  PutU32(&out,
         static_cast<std::uint32_t>(12 + 8 + text.size() + (bin.empty() ? 0 : 8 + bin.size())));
  PutU32(&out, static_cast<std::uint32_t>(text.size()));
  PutU32(&out, 0x4E4F534A);
  out.insert(out.end(), text.begin(), text.end());
  if (!bin.empty()) {
    PutU32(&out, static_cast<std::uint32_t>(bin.size()));
    PutU32(&out, 0x004E4942);
    out.insert(out.end(), bin.begin(), bin.end());
  }
  return out;
}

// One triangle with three morph targets (a, b, c), instanced by node 1; node 0 and 2 hold
// no mesh. buffers[0].byteLength is 146: two bytes past the float data, so the BIN chunk is
// padded (148) and the writer must start after the padding.
std::vector<std::uint8_t> TriangleGlb() {
  std::vector<float> floats = {0, 0, 0, 1, 0, 0, 0, 1, 0};  // POSITION
  for (int t = 0; t < 3; ++t) {
    for (int v = 0; v < 9; ++v)
      floats.push_back(v % 3 == 1 ? 0.1f * static_cast<float>(t + 1) : 0.0f);
  }
  std::vector<std::uint8_t> bin(floats.size() * 4);
  std::memcpy(bin.data(), floats.data(), bin.size());
  bin.push_back(7);
  bin.push_back(9);
  json views = json::array(), accessors = json::array();
  for (int k = 0; k < 4; ++k) {
    views.push_back({{"buffer", 0}, {"byteOffset", 36 * k}, {"byteLength", 36}});
    accessors.push_back({{"bufferView", k},
                         {"componentType", 5126},
                         {"count", 3},
                         {"type", "VEC3"},
                         {"min", {0, 0, 0}},
                         {"max", {1, 1, 0}}});
  }
  json doc = {{"asset", {{"version", "2.0"}}},
              {"scene", 0},
              {"scenes", {{{"nodes", {0, 1, 2}}}}},
              {"nodes", {{{"name", "root"}}, {{"name", "face"}, {"mesh", 0}}, {{"name", "other"}}}},
              {"meshes",
               {{{"name", "tri"},
                 {"extras", {{"targetNames", {"a", "b", "c"}}}},
                 {"primitives",
                  {{{"attributes", {{"POSITION", 0}}},
                    {"targets", {{{"POSITION", 1}}, {{"POSITION", 2}}, {{"POSITION", 3}}}}}}}}}},
              {"buffers", {{{"byteLength", 146}}}},
              {"bufferViews", views},
              {"accessors", accessors}};
  return MakeGlb(doc, bin);
}

const std::vector<std::string> kTargets = {"a", "b", "c"};

NamedClip TestClip(double delay_s) {
  const std::vector<std::string> shapes = {"c", "b"};
  const std::vector<double> apex = {0.8, 0.35};
  ClipTiming timing;
  timing.fps = 20;
  timing.onset_s = 0.3;
  timing.hold_s = 0.2;
  timing.offset_s = 0.4;
  auto clip = MakeClip(shapes, apex, timing, {FaceSide::kLeft, delay_s});
  REQUIRE(clip);
  return {"smile", *clip};
}

}  // namespace

TEST_CASE("gltf write: one LINEAR weights animation per clip, all targets, asset intact",
          "[gltf_write]") {
  const std::vector<std::uint8_t> in = TriangleGlb();
  const std::vector<NamedClip> clips = {TestClip(0.0), TestClip(0.05)};
  auto out = AppendMorphAnimations(in, 0, kTargets, clips);
  REQUIRE(out);
  const test::TestGlb g = test::ReadTestGlb(*out);
  const test::TestGlb before = test::ReadTestGlb(in);

  // The original objects are unchanged and come first; the old BIN bytes are a prefix.
  for (const char* key : {"nodes", "meshes", "scenes"}) CHECK(g.doc[key] == before.doc[key]);
  for (std::size_t k = 0; k < 4; ++k) {
    CHECK(g.doc["bufferViews"][k] == before.doc["bufferViews"][k]);
    CHECK(g.doc["accessors"][k] == before.doc["accessors"][k]);
  }
  REQUIRE(g.bin.size() >= before.bin.size());
  CHECK(std::equal(before.bin.begin(), before.bin.end(), g.bin.begin()));
  // byteLength fixed up: it covers the new data and fits the chunk.
  const std::size_t byte_length = g.doc["buffers"][0]["byteLength"].get<std::size_t>();
  CHECK(byte_length <= g.bin_chunk_length);
  CHECK(byte_length + 3 >= g.bin_chunk_length);

  REQUIRE(g.doc["animations"].size() == 2);
  for (std::size_t a = 0; a < 2; ++a) {
    const json& anim = g.doc["animations"][a];
    CHECK(anim["name"] == (a == 0 ? "smile" : "smile (2)"));
    REQUIRE(anim["samplers"].size() == 1);
    CHECK(anim["samplers"][0]["interpolation"] == "LINEAR");
    // One channel: node 1 is the only one instancing the mesh.
    REQUIRE(anim["channels"].size() == 1);
    CHECK(anim["channels"][0]["target"] == json{{"node", 1}, {"path", "weights"}});
    CHECK(anim["channels"][0]["sampler"] == 0);
    const std::size_t input = anim["samplers"][0]["input"].get<std::size_t>();
    const std::size_t output = anim["samplers"][0]["output"].get<std::size_t>();
    CHECK(g.doc["bufferViews"][g.doc["accessors"][input]["bufferView"].get<std::size_t>()]
               ["byteOffset"]
                   .get<std::size_t>() >= 148);  // after the padded original chunk
    const std::vector<float> times = test::ReadTestFloats(g, input);
    const std::vector<float> weights = test::ReadTestFloats(g, output);
    const Clip& clip = clips[a].clip;
    REQUIRE(times.size() == clip.times.size());
    REQUIRE(weights.size() == 3 * times.size());
    CHECK(g.doc["accessors"][input]["min"][0].get<float>() == times.front());
    CHECK(g.doc["accessors"][input]["max"][0].get<float>() == times.back());
    for (std::size_t k = 0; k < times.size(); ++k) {
      CHECK(times[k] == static_cast<float>(clip.times[k]));
      CHECK(weights[3 * k + 0] == 0.0f);                                   // "a": not in the clip
      CHECK(weights[3 * k + 1] == static_cast<float>(clip.curves[1][k]));  // "b"
      CHECK(weights[3 * k + 2] == static_cast<float>(clip.curves[0][k]));  // "c"
    }
  }
  // Core's reader reads the same mesh from the result.
  auto p_in = ReadGltfPrimitive(in, 0, 0);
  auto p_out = ReadGltfPrimitive(*out, 0, 0);
  REQUIRE(p_in);
  REQUIRE(p_out);
  CHECK(p_out->positions == p_in->positions);
  REQUIRE(p_out->targets.size() == 3);
  for (std::size_t t = 0; t < 3; ++t) CHECK(p_out->targets[t] == p_in->targets[t]);

  // The same input gives the same bytes.
  auto again = AppendMorphAnimations(in, 0, kTargets, clips);
  REQUIRE(again);
  CHECK(*again == *out);
}

TEST_CASE("gltf write: clip names never repeat the asset's own animation names", "[gltf_write]") {
  json doc = {
      {"asset", {{"version", "2.0"}}},
      {"nodes", {{{"mesh", 0}}}},
      {"meshes",
       {{{"primitives",
          {{{"attributes", json::object()},
            {"targets", {json::object(), json::object(), json::object()}}}}}}}},
      {"animations",
       {{{"name", "smile"}, {"samplers", json::array()}, {"channels", json::array()}},
        {{"name", "smile (2)"}, {"samplers", json::array()}, {"channels", json::array()}}}}};
  const std::vector<NamedClip> clips = {TestClip(0.0), TestClip(0.05)};  // both "smile"
  auto out = AppendMorphAnimations(MakeGlb(doc, {}), 0, kTargets, clips);
  REQUIRE(out);
  const test::TestGlb g = test::ReadTestGlb(*out);
  REQUIRE(g.doc["animations"].size() == 4);
  // The asset's own come first, unchanged; the clips follow, in order, under new names.
  CHECK(g.doc["animations"][0]["name"] == "smile");
  CHECK(g.doc["animations"][1]["name"] == "smile (2)");
  CHECK(g.doc["animations"][2]["name"] == "smile (3)");
  CHECK(g.doc["animations"][3]["name"] == "smile (4)");
  CHECK(g.doc["animations"][2]["channels"].size() == 1);
}

TEST_CASE("gltf write: a GLB without a BIN chunk gets one", "[gltf_write]") {
  json doc = {{"asset", {{"version", "2.0"}}},
              {"nodes", {{{"mesh", 0}}}},
              {"meshes",
               {{{"primitives",
                  {{{"attributes", json::object()},
                    {"targets", {json::object(), json::object(), json::object()}}}}}}}}};
  const std::vector<NamedClip> clips = {TestClip(0.0)};
  auto out = AppendMorphAnimations(MakeGlb(doc, {}), 0, kTargets, clips);
  REQUIRE(out);
  const test::TestGlb g = test::ReadTestGlb(*out);
  REQUIRE(g.doc["buffers"].size() == 1);
  CHECK(g.doc["buffers"][0]["byteLength"].get<std::size_t>() == g.bin.size());
  const std::vector<float> w =
      test::ReadTestFloats(g, g.doc["animations"][0]["samplers"][0]["output"].get<std::size_t>());
  CHECK(w.size() == 3 * clips[0].clip.times.size());
}

TEST_CASE("gltf write: errors name the problem, never crash", "[gltf_write]") {
  const std::vector<std::uint8_t> in = TriangleGlb();
  const std::vector<NamedClip> clips = {TestClip(0.0)};
  // The mesh index, a target count that differs from the rig's.
  auto no_mesh = AppendMorphAnimations(in, 1, kTargets, clips);
  REQUIRE_FALSE(no_mesh);
  CHECK(no_mesh.error().field() == "mesh");
  const std::vector<std::string> two = {"b", "c"};
  auto count = AppendMorphAnimations(in, 0, two, clips);
  REQUIRE_FALSE(count);
  CHECK(count.error().code() == StatusCode::kInvalidArgument);
  CHECK(count.error().field() == "mesh");
  // A clip shape that is not a target.
  const std::vector<std::string> other = {"a", "b", "x"};
  auto unknown = AppendMorphAnimations(in, 0, other, clips);
  REQUIRE_FALSE(unknown);
  CHECK(unknown.error().message().find("'c'") != std::string::npos);
  // Every truncation of the file is an error, not a crash.
  for (std::size_t n = 0; n < in.size(); n += 7) {
    auto cut = AppendMorphAnimations(std::span(in.data(), n), 0, kTargets, clips);
    CHECK_FALSE(cut);
  }
  // No node instances the mesh.
  json doc = {{"asset", {{"version", "2.0"}}},
              {"meshes",
               {{{"primitives",
                  {{{"attributes", json::object()},
                    {"targets", {json::object(), json::object(), json::object()}}}}}}}}};
  auto orphan = AppendMorphAnimations(MakeGlb(doc, {}), 0, kTargets, clips);
  REQUIRE_FALSE(orphan);
  CHECK(orphan.error().code() == StatusCode::kFailedPrecondition);
}
