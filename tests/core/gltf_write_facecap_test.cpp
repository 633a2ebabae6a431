// tests/core/gltf_write_facecap_test.cpp — clips appended to the shared facecap.glb
// (EXT_meshopt_compression + KHR_mesh_quantization, 52 morph targets on mesh 2): the
// compression extension, its buffers and views stay as they were, core's reader still
// decodes the same mesh from the result, and the test reader finds the animations. CTest
// skips this file when the shared rigs are absent (tests/run-needing-rigs.sh).
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "glb_test_reader.h"
#include "smiled/animation.h"
#include "smiled/gltf_write.h"
#include "smiled/rig_io.h"

namespace {

using namespace smiled;

std::vector<std::uint8_t> FacecapGlb() {
  const char* dir = std::getenv("SMILED_RIGS_DIR");
  std::ifstream in(std::string(dir != nullptr ? dir : "../shared/rigs") + "/facecap.glb",
                   std::ios::binary);
  REQUIRE(in.good());
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

}  // namespace

TEST_CASE("gltf write facecap: meshopt asset kept, animations appended", "[gltf_write_facecap]") {
  const std::vector<std::uint8_t> in = FacecapGlb();
  auto prim = ReadGltfPrimitive(in, 2, 0);
  REQUIRE(prim);
  REQUIRE(prim->target_names.size() == 52);
  const std::vector<std::string> shapes = {"mouthSmile_L", "mouthSmile_R", "jawOpen"};
  const std::vector<double> apex = {0.7, 0.6, 0.1};
  auto clip = MakeClip(shapes, apex, ClipTiming{}, {FaceSide::kRight, 0.04});
  REQUIRE(clip);
  const std::vector<NamedClip> clips = {{"smile 0", *clip}};
  auto out = AppendMorphAnimations(in, 2, prim->target_names, clips);
  REQUIRE(out);

  const test::TestGlb before = test::ReadTestGlb(in);
  const test::TestGlb g = test::ReadTestGlb(*out);
  CHECK(g.doc["extensionsUsed"] == before.doc["extensionsUsed"]);
  CHECK(g.doc["extensionsRequired"] == before.doc["extensionsRequired"]);
  // Every buffer but the BIN chunk's (the meshopt fallback among them) is unchanged, and so
  // is every original view and accessor, compressed ones included.
  REQUIRE(g.doc["buffers"].size() == before.doc["buffers"].size());
  for (std::size_t b = 1; b < g.doc["buffers"].size(); ++b) {
    CHECK(g.doc["buffers"][b] == before.doc["buffers"][b]);
  }
  for (const char* key : {"bufferViews", "accessors"}) {
    for (std::size_t k = 0; k < before.doc[key].size(); ++k) {
      CHECK(g.doc[key][k] == before.doc[key][k]);
    }
  }
  CHECK(std::equal(before.bin.begin(), before.bin.end(), g.bin.begin()));

  // Core's reader decodes the same mesh and targets (meshopt still works).
  auto after = ReadGltfPrimitive(*out, 2, 0);
  REQUIRE(after);
  CHECK(after->positions == prim->positions);
  REQUIRE(after->targets.size() == 52);
  for (std::size_t t = 0; t < 52; ++t) CHECK(after->targets[t] == prim->targets[t]);

  const std::size_t offset =
      before.doc.contains("animations") ? before.doc["animations"].size() : 0;
  REQUIRE(g.doc["animations"].size() == offset + 1);
  const nlohmann::json& sampler = g.doc["animations"][offset]["samplers"][0];
  const std::vector<float> times = test::ReadTestFloats(g, sampler["input"].get<std::size_t>());
  const std::vector<float> w = test::ReadTestFloats(g, sampler["output"].get<std::size_t>());
  REQUIRE(times.size() == clip->times.size());
  REQUIRE(w.size() == 52 * times.size());
  for (std::size_t s = 0; s < shapes.size(); ++s) {
    std::size_t target = 0;
    while (prim->target_names[target] != shapes[s]) ++target;
    for (std::size_t k = 0; k < times.size(); ++k) {
      CHECK(w[52 * k + target] == static_cast<float>(clip->curves[s][k]));
    }
  }
}
