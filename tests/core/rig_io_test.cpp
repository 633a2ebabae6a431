// Tests of the rig model and its loaders: compact JSON and glTF binary (plain, quantised,
// sparse and meshopt-compressed GLBs built here), and every malformed-input error.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <meshoptimizer.h>
#include <Eigen/Geometry>
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "smiled/features.h"
#include "smiled/rig.h"
#include "smiled/rig_io.h"

namespace smiled::testing {

using Json = nlohmann::json;

// A mesh primitive for the GLB writer below.
struct PlainMesh {
  Eigen::Matrix3Xf positions;
  std::vector<Eigen::Matrix3Xf> targets;
  std::vector<std::string> target_names;
  std::vector<std::uint32_t> indices;
};

// Packs a glTF document and a BIN chunk into a GLB 2.0 container (chunks padded to 4).
std::vector<std::uint8_t> PackGlb(const Json& doc, const std::vector<std::uint8_t>& bin) {
  std::string json = doc.dump();
  while (json.size() % 4 != 0) json += ' ';
  std::vector<std::uint8_t> body = bin;
  while (body.size() % 4 != 0) body.push_back(0);
  std::vector<std::uint8_t> out;
  const auto put = [&](std::uint32_t v) {
    for (int i = 0; i < 4; ++i) out.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
  };
  const std::size_t total = 12 + 8 + json.size() + (bin.empty() ? 0 : 8 + body.size());
  put(0x46546C67);
  put(2);
  put(static_cast<std::uint32_t>(total));
  put(static_cast<std::uint32_t>(json.size()));
  put(0x4E4F534A);
  out.insert(out.end(), json.begin(), json.end());
  if (!bin.empty()) {
    put(static_cast<std::uint32_t>(body.size()));
    put(0x004E4942);
    out.insert(out.end(), body.begin(), body.end());
  }
  return out;
}

namespace {
std::uint64_t AppendBytes(std::vector<std::uint8_t>* bin, const void* data, std::size_t size) {
  while (bin->size() % 4 != 0) bin->push_back(0);
  const std::uint64_t offset = bin->size();
  const auto* p = static_cast<const std::uint8_t*>(data);
  bin->insert(bin->end(), p, p + size);
  return offset;
}
}  // namespace

// A plain glTF (float POSITION and targets, uint32 indices, no extension) of one mesh
// (index 0). `nodes` is the node array (the caller sets "mesh": 0 where it is instanced).
Json PlainMeshDoc(const PlainMesh& mesh, const Json& nodes, std::vector<std::uint8_t>* bin) {
  Json doc = {{"asset", {{"version", "2.0"}, {"generator", "smiled tests"}}}};
  Json views = Json::array(), accessors = Json::array();
  const auto add_vec3 = [&](const Eigen::Matrix3Xf& m) {
    const std::uint64_t offset =
        AppendBytes(bin, m.data(), static_cast<std::size_t>(m.size()) * sizeof(float));
    views.push_back({{"buffer", 0},
                     {"byteOffset", offset},
                     {"byteLength", static_cast<std::uint64_t>(m.size()) * 4}});
    const Eigen::Vector3f lo = m.rowwise().minCoeff(), hi = m.rowwise().maxCoeff();
    accessors.push_back({{"bufferView", views.size() - 1},
                         {"componentType", 5126},
                         {"count", m.cols()},
                         {"type", "VEC3"},
                         {"min", {lo.x(), lo.y(), lo.z()}},
                         {"max", {hi.x(), hi.y(), hi.z()}}});
    return accessors.size() - 1;
  };
  Json primitive = {{"attributes", {{"POSITION", add_vec3(mesh.positions)}}}, {"mode", 4}};
  if (!mesh.targets.empty()) {
    Json targets = Json::array();
    for (const Eigen::Matrix3Xf& t : mesh.targets) targets.push_back({{"POSITION", add_vec3(t)}});
    primitive["targets"] = targets;
  }
  if (!mesh.indices.empty()) {
    const std::uint64_t offset = AppendBytes(bin, mesh.indices.data(), mesh.indices.size() * 4);
    views.push_back(
        {{"buffer", 0}, {"byteOffset", offset}, {"byteLength", mesh.indices.size() * 4}});
    accessors.push_back({{"bufferView", views.size() - 1},
                         {"componentType", 5125},
                         {"count", mesh.indices.size()},
                         {"type", "SCALAR"}});
    primitive["indices"] = accessors.size() - 1;
  }
  Json m = {{"primitives", Json::array({primitive})}};
  if (!mesh.target_names.empty()) m["extras"] = {{"targetNames", mesh.target_names}};
  doc["meshes"] = Json::array({m});
  doc["accessors"] = accessors;
  doc["bufferViews"] = views;
  doc["nodes"] = nodes;
  doc["scenes"] = Json::array({{{"nodes", Json::array({0})}}});
  doc["scene"] = 0;
  return doc;
}

std::vector<std::uint8_t> WritePlainGlb(const PlainMesh& mesh, const Json& nodes) {
  std::vector<std::uint8_t> bin;
  Json doc = PlainMeshDoc(mesh, nodes, &bin);
  doc["buffers"] = Json::array({{{"byteLength", bin.size()}}});
  return PackGlb(doc, bin);
}

}  // namespace smiled::testing

namespace smiled {
namespace {

using testing::Json;
using testing::PlainMesh;

// ---- a small synthetic face ---------------------------------------------------------------

// Vertices: 0 upper lip, 1 lower lip, 2 left corner, 3 right corner, 4 spare.
PlainMesh SyntheticMesh() {
  PlainMesh m;
  m.positions.resize(3, 5);
  m.positions << 0.0f, 0.0f, 2.0f, -2.0f, 1.0f,  //
      -4.0f, -4.5f, -4.1f, -4.1f, 1.0f,          //
      1.0f, 1.0f, 0.0f, 0.0f, 0.0f;
  Eigen::Matrix3Xf smile = Eigen::Matrix3Xf::Zero(3, 5);
  smile.col(2) << 0.8f, 0.9f, -1.0f;
  Eigen::Matrix3Xf jaw = Eigen::Matrix3Xf::Zero(3, 5);
  jaw.col(1) << 0.0f, -3.0f, -1.0f;
  jaw.col(2) << -0.4f, -1.0f, 0.0f;
  jaw.col(3) << 0.4f, -1.0f, 0.0f;
  m.targets = {smile, jaw};
  m.target_names = {"mouthSmile_L", "jawOpen"};
  m.indices = {0, 1, 2, 0, 1, 3, 2, 3, 4};
  return m;
}

// Node 0 (root, TRS) → node 1 (matrix) → node 2 (TRS, instances mesh 0); eyes are nodes 3, 4
// under the root.
Json SyntheticNodes() {
  const Eigen::Quaterniond q(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 0.2, 0).normalized()));
  Json root = {{"name", "root"},
               {"translation", {1.0, 2.0, 3.0}},
               {"rotation", {q.x(), q.y(), q.z(), q.w()}},
               {"scale", {2.0, 2.0, 2.0}},
               {"children", {1, 3, 4}}};
  // Column-major 4×4: a 90° turn about Z and a shift.
  Json mid = {{"name", "mid"},
              {"matrix", {0, 1, 0, 0, -1, 0, 0, 0, 0, 0, 1, 0, 0.5, 0, 0, 1}},
              {"children", {2}}};
  Json head = {
      {"name", "head"}, {"mesh", 0}, {"translation", {0.0, 0.1, 0.0}}, {"scale", {0.5, 0.5, 0.5}}};
  Json eye_l = {{"name", "eye_l"}, {"translation", {3.0, 3.0, 0.5}}};
  Json eye_r = {{"name", "eye_r"}, {"translation", {-3.0, 3.0, 0.5}}};
  return Json::array({root, mid, head, eye_l, eye_r});
}

Eigen::Matrix4d Trs(const Eigen::Vector3d& t, const Eigen::Quaterniond& q, double s) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = q.toRotationMatrix() * s;
  m.topRightCorner<3, 1>() = t;
  return m;
}

Eigen::Matrix4d SyntheticRootWorld() {
  return Trs({1, 2, 3},
             Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 0.2, 0).normalized())),
             2.0);
}

Eigen::Matrix4d SyntheticMeshWorld() {
  Eigen::Matrix4d mid = Eigen::Matrix4d::Identity();
  mid << 0, -1, 0, 0.5, 1, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1;
  return SyntheticRootWorld() * mid * Trs({0, 0.1, 0}, Eigen::Quaterniond::Identity(), 0.5);
}

GltfRigSpec SyntheticSpec() {
  GltfRigSpec spec;
  spec.mesh = 0;
  spec.name = "synthetic";
  spec.upper_lip = *ParseLandmarkRef("0");
  spec.lower_lip = *ParseLandmarkRef("1");
  spec.mouth_corner_left = *ParseLandmarkRef("2");
  spec.mouth_corner_right = *ParseLandmarkRef("3");
  spec.pupil_left = *ParseLandmarkRef("node:eye_l");
  spec.pupil_right = *ParseLandmarkRef("node:eye_r");
  return spec;
}

std::span<const std::uint8_t> Bytes(const std::vector<std::uint8_t>& v) { return v; }

void CheckSyntheticRig(const Rig& rig) {
  REQUIRE(rig.blendshapes.size() == 2);
  CHECK(rig.blendshapes[0].name == "mouthSmileLeft");
  CHECK(rig.blendshapes[0].source_name == "mouthSmile_L");
  CHECK(rig.blendshapes[1].name == "jawOpen");
  const Eigen::Matrix4d world = SyntheticMeshWorld();
  const PlainMesh mesh = SyntheticMesh();
  const int upper = FindControlPoint(rig, kUpperLip);
  const int corner = FindControlPoint(rig, kMouthCornerLeft);
  const Eigen::Vector3d expected_upper = (world * Eigen::Vector4d(0, -4, 1, 1)).head<3>();
  CHECK((rig.neutral.col(upper) - expected_upper).norm() < 1e-6);
  const Eigen::Vector3d expected_delta =
      world.topLeftCorner<3, 3>() * mesh.targets[0].col(2).cast<double>();
  CHECK((rig.blendshapes[0].deltas.col(corner) - expected_delta).norm() < 1e-6);
  const Eigen::Vector3d eye = (SyntheticRootWorld() * Eigen::Vector4d(3, 3, 0.5, 1)).head<3>();
  CHECK((rig.neutral.col(FindControlPoint(rig, kPupilLeft)) - eye).norm() < 1e-9);
}

// ---- compact JSON -------------------------------------------------------------------------

std::string SmallCompactRig() {
  return R"({"name": "tiny", "units": "cm", "up": [0, 1, 0],
    "control_points": {"upper_lip": [0, -4, 1], "lower_lip": [0, -4.5, 1],
                       "mouth_corner_left": [2, -4.1, 0], "pupil_left": [3, 3, 0],
                       "pupil_right": [-3, 3, 0], "nose": [0, 0, 3]},
    "blendshapes": [
      {"name": "mouthSmileLeft", "source_name": "mouthSmile_L",
       "deltas": {"mouth_corner_left": [0.8, 0.9, -1]}},
      {"name": "jawOpen", "deltas": {"lower_lip": [0, -3, -1], "mouth_corner_left": [-0.4, -1, 0]}}],
    "correctives": [{"name": "smile_jaw", "shapes": ["mouthSmileLeft", "jawOpen"],
                     "deltas": {"mouth_corner_left": [0.1, 0.2, 0]}}]})";
}

TEST_CASE("rig_io: compact JSON parses, evaluates X(w) with correctives, and round-trips",
          "[rig_io]") {
  Result<Rig> rig = ParseCompactRig(SmallCompactRig());
  REQUIRE(rig.has_value());
  CHECK(rig->name == "tiny");
  CHECK(rig->points.size() == 6);
  REQUIRE(rig->blendshapes.size() == 2);
  CHECK(rig->blendshapes[1].source_name == "jawOpen");
  REQUIRE(rig->correctives.size() == 1);
  Eigen::VectorXd w(2);
  w << 0.5, 0.4;
  Result<Eigen::Matrix3Xd> x = EvaluateRigPoints(*rig, w);
  REQUIRE(x.has_value());
  const int c = FindControlPoint(*rig, kMouthCornerLeft);
  const Eigen::Vector3d expected =
      Eigen::Vector3d(2, -4.1, 0) + 0.5 * Eigen::Vector3d(0.8, 0.9, -1) +
      0.4 * Eigen::Vector3d(-0.4, -1, 0) + 0.2 * Eigen::Vector3d(0.1, 0.2, 0);
  CHECK((x->col(c) - expected).norm() < 1e-12);
  CHECK(RigFeatures(*rig, w).has_value());

  const std::string text = WriteCompactRig(*rig);
  Result<Rig> again = ParseCompactRig(text);
  REQUIRE(again.has_value());
  CHECK(again->points == rig->points);
  CHECK(again->neutral == rig->neutral);
  CHECK(again->up == rig->up);
  CHECK(again->units == "cm");
  CHECK(again->blendshapes[0].deltas == rig->blendshapes[0].deltas);
  CHECK(again->blendshapes[0].source_name == "mouthSmile_L");
  CHECK(again->correctives[0].deltas == rig->correctives[0].deltas);
  CHECK(again->correctives[0].shape_b == rig->correctives[0].shape_b);
  CHECK(WriteCompactRig(*again) == text);
}

TEST_CASE("rig_io: WeightsFromNames and canonical names", "[rig_io]") {
  const Rig rig = *ParseCompactRig(SmallCompactRig());
  const std::vector<std::pair<std::string, double>> named = {{"jawOpen", 0.25}};
  Result<Eigen::VectorXd> w = WeightsFromNames(rig, named);
  REQUIRE(w.has_value());
  CHECK((*w)(1) == 0.25);
  const std::vector<std::pair<std::string, double>> bad = {{"nope", 0.25}};
  CHECK(WeightsFromNames(rig, bad).error().code() == StatusCode::kNotFound);
  CHECK(CanonicalBlendshapeName("mouthSmile_L") == "mouthSmileLeft");
  CHECK(CanonicalBlendshapeName("eyeBlink_R") == "eyeBlinkRight");
  CHECK(CanonicalBlendshapeName("jawOpen") == "jawOpen");
  CHECK(CanonicalBlendshapeName("_L") == "_L");
}

TEST_CASE("rig_io: malformed compact JSON gives specific errors", "[rig_io]") {
  const auto error_of = [](const std::string& text) {
    Result<Rig> r = ParseCompactRig(text);
    REQUIRE_FALSE(r.has_value());
    return r.error();
  };
  const Json base = Json::parse(SmallCompactRig());
  const auto mutate = [&](auto&& f) {
    Json j = base;
    f(j);
    return j.dump();
  };
  CHECK(error_of("{not json").code() == StatusCode::kInvalidArgument);
  CHECK(error_of("[1,2]").code() == StatusCode::kInvalidArgument);
  CHECK(error_of("").code() == StatusCode::kInvalidArgument);
  CHECK(error_of(mutate([](Json& j) { j.erase("control_points"); })).field() == "control_points");
  CHECK(error_of(mutate([](Json& j) { j["control_points"].erase("pupil_left"); })).field() ==
        "control_points.pupil_left");
  CHECK(error_of(mutate([](Json& j) {
          j["control_points"]["upper_lip"] = {1, 2};
        })).field() == "control_points.upper_lip");
  CHECK(error_of(mutate([](Json& j) {
          j["control_points"]["upper_lip"] = {1, "x", 2};
        })).field() == "control_points.upper_lip");
  CHECK(error_of(mutate([](Json& j) { j["up"] = {0, 0, 0}; })).field() == "up");
  CHECK(error_of(mutate([](Json& j) { j["blendshapes"] = 3; })).field() == "blendshapes");
  CHECK(error_of(mutate([](Json& j) { j["blendshapes"][1]["name"] = "mouthSmileLeft"; }))
            .message()
            .find("duplicate") != std::string::npos);
  CHECK(error_of(mutate([](Json& j) { j["blendshapes"][1].erase("name"); })).field() ==
        "blendshapes[1].name");
  CHECK(error_of(mutate([](Json& j) { j["blendshapes"][1]["name"] = ""; })).field() ==
        "blendshapes[1].name");
  CHECK(error_of(mutate([](Json& j) {
          j["blendshapes"][0]["deltas"]["chin"] = {0, 0, 0};
        })).field() == "blendshapes[0].deltas.chin");
  CHECK(error_of(mutate([](Json& j) { j["blendshapes"][0].erase("deltas"); })).field() ==
        "blendshapes[0].deltas");
  CHECK(error_of(mutate([](Json& j) {
          j["correctives"][0]["shapes"] = {"jawOpen", "jawOpen"};
        })).field() == "correctives[0].shapes");
  CHECK(error_of(mutate([](Json& j) {
          j["correctives"][0]["shapes"] = {"jawOpen", "x"};
        })).field() == "correctives[0].shapes");
  // Non-finite numbers: JSON has no NaN, but overflowing literals parse to ±inf.
  std::string inf_text = SmallCompactRig();
  inf_text.replace(inf_text.find("[0, -4, 1]"), 10, "[0, -4e999, 1]");
  const Status inf = error_of(inf_text);
  CHECK(inf.code() == StatusCode::kInvalidArgument);
}

TEST_CASE("rig_io: ValidateRig catches inconsistent structs", "[rig_io]") {
  Rig rig = *ParseCompactRig(SmallCompactRig());
  CHECK(ValidateRig(rig).ok());
  Rig bad = rig;
  bad.blendshapes[0].deltas.resize(3, 2);
  CHECK(ValidateRig(bad).field() == "blendshapes[0].deltas");
  bad = rig;
  bad.neutral(0, 0) = std::numeric_limits<double>::infinity();
  CHECK_FALSE(ValidateRig(bad).ok());
  bad = rig;
  bad.points[1] = bad.points[0];
  CHECK_FALSE(ValidateRig(bad).ok());
  bad = rig;
  bad.correctives[0].shape_a = 7;
  CHECK(ValidateRig(bad).field() == "correctives[0].shapes");
}

// ---- landmarks ----------------------------------------------------------------------------

TEST_CASE("rig_io: landmark references parse", "[rig_io]") {
  Result<LandmarkRef> v = ParseLandmarkRef("1453");
  REQUIRE(v.has_value());
  CHECK(v->kind == LandmarkRef::Kind::kVertex);
  CHECK(v->vertex == 1453);
  Result<LandmarkRef> n = ParseLandmarkRef("node:grp_eyeRight");
  REQUIRE(n.has_value());
  CHECK(n->kind == LandmarkRef::Kind::kNode);
  CHECK(n->node == "grp_eyeRight");
  Result<LandmarkRef> p = ParseLandmarkRef("0.3289, 0.2612251,-4.2e-1");
  REQUIRE(p.has_value());
  CHECK(p->kind == LandmarkRef::Kind::kPoint);
  CHECK(p->point.isApprox(Eigen::Vector3d(0.3289, 0.2612251, -0.42)));
  for (const char* bad : {"", "-1", "12a", "4294967296", "node:", "1,2", "1,2,3,4", "1,,3",
                          "1,nan,3", "1,inf,3", "x,y,z", "1e999,0,0"}) {
    INFO(bad);
    CHECK(ParseLandmarkRef(bad).error().code() == StatusCode::kInvalidArgument);
  }
}

// ---- glTF binary: plain --------------------------------------------------------------------

TEST_CASE("rig_io: a plain GLB loads in the world frame", "[rig_io]") {
  const std::vector<std::uint8_t> glb = testing::WritePlainGlb(SyntheticMesh(), SyntheticNodes());
  Result<Rig> rig = LoadGltfRig(Bytes(glb), SyntheticSpec());
  REQUIRE(rig.has_value());
  CheckSyntheticRig(*rig);
  CHECK(RigFeatures(*rig, Eigen::VectorXd::Zero(2)).has_value());

  Result<GltfPrimitiveData> prim = ReadGltfPrimitive(Bytes(glb), 0, 0);
  REQUIRE(prim.has_value());
  CHECK(prim->positions.isApprox(SyntheticMesh().positions));
  CHECK(prim->indices == SyntheticMesh().indices);
  CHECK(prim->world.isApprox(SyntheticMeshWorld()));

  // The compact form of an imported rig reloads identically.
  Result<Rig> again = ParseCompactRig(WriteCompactRig(*rig));
  REQUIRE(again.has_value());
  CHECK(again->blendshapes[0].deltas == rig->blendshapes[0].deltas);
  const Eigen::VectorXd w = Eigen::VectorXd::Constant(2, 0.3);
  CHECK(*RigFeatures(*again, w) == *RigFeatures(*rig, w));

  // Point landmarks and extra points.
  GltfRigSpec spec = SyntheticSpec();
  spec.pupil_left = *ParseLandmarkRef("7,8,0.5");
  spec.extra_points = {{"spare", *ParseLandmarkRef("4")}};
  Result<Rig> with_points = LoadGltfRig(Bytes(glb), spec);
  REQUIRE(with_points.has_value());
  CHECK(with_points->neutral.col(FindControlPoint(*with_points, kPupilLeft)) ==
        Eigen::Vector3d(7, 8, 0.5));
  CHECK(FindControlPoint(*with_points, "spare") >= 0);
}

// Rewrites the mesh's POSITION and first target as quantised int16 (normalized) / sparse.
std::vector<std::uint8_t> QuantizedSyntheticGlb(bool normalized) {
  const PlainMesh mesh = SyntheticMesh();
  std::vector<std::uint8_t> bin;
  Json doc = testing::PlainMeshDoc(mesh, SyntheticNodes(), &bin);
  // POSITION as int16 VEC3 with stride 8 (padded), q = round(p * 1000) (or p/8 normalized).
  std::vector<std::int16_t> q;
  for (Eigen::Index v = 0; v < mesh.positions.cols(); ++v) {
    for (int c = 0; c < 3; ++c) {
      const float p = mesh.positions(c, v);
      q.push_back(
          static_cast<std::int16_t>(std::lround(normalized ? p / 8.0f * 32767.0f : p * 1000.0f)));
    }
    q.push_back(0);
  }
  while (bin.size() % 4 != 0) bin.push_back(0);
  const std::size_t offset = bin.size();
  bin.resize(offset + q.size() * 2);
  std::memcpy(bin.data() + offset, q.data(), q.size() * 2);
  doc["bufferViews"].push_back(
      {{"buffer", 0}, {"byteOffset", offset}, {"byteLength", q.size() * 2}, {"byteStride", 8}});
  doc["accessors"][0] = {{"bufferView", doc["bufferViews"].size() - 1},
                         {"componentType", 5122},
                         {"normalized", normalized},
                         {"count", mesh.positions.cols()},
                         {"type", "VEC3"}};
  // Target 0 as a sparse accessor with no bufferView: only vertex 2 moves.
  const Eigen::Vector3f d = mesh.targets[0].col(2);
  const std::uint16_t index = 2;
  while (bin.size() % 4 != 0) bin.push_back(0);
  const std::size_t ioff = bin.size();
  bin.resize(ioff + 4);
  std::memcpy(bin.data() + ioff, &index, 2);
  const std::size_t voff = bin.size();
  bin.resize(voff + 12);
  std::memcpy(bin.data() + voff, d.data(), 12);
  doc["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", ioff}, {"byteLength", 2}});
  doc["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", voff}, {"byteLength", 12}});
  const std::size_t nv = doc["bufferViews"].size();
  doc["accessors"][1] = {{"componentType", 5126},
                         {"count", mesh.positions.cols()},
                         {"type", "VEC3"},
                         {"sparse",
                          {{"count", 1},
                           {"indices", {{"bufferView", nv - 2}, {"componentType", 5123}}},
                           {"values", {{"bufferView", nv - 1}}}}}};
  // Scale the mesh node so the quantised units become the original ones.
  Json& head = doc["nodes"][2];
  const double s = normalized ? 8.0 : 1e-3;
  head["scale"] = {0.5 * s, 0.5 * s, 0.5 * s};
  doc["extensionsUsed"] = {"KHR_mesh_quantization"};
  doc["extensionsRequired"] = {"KHR_mesh_quantization"};
  doc["buffers"] = Json::array({{{"byteLength", bin.size()}}});
  return testing::PackGlb(doc, bin);
}

TEST_CASE("rig_io: KHR_mesh_quantization (normalized or not) and sparse accessors", "[rig_io]") {
  for (bool normalized : {false, true}) {
    INFO("normalized " << normalized);
    const std::vector<std::uint8_t> glb = QuantizedSyntheticGlb(normalized);
    Result<Rig> rig = LoadGltfRig(Bytes(glb), SyntheticSpec());
    REQUIRE(rig.has_value());
    const Eigen::Matrix4d world = SyntheticMeshWorld();
    const int upper = FindControlPoint(*rig, kUpperLip);
    CHECK((rig->neutral.col(upper) - (world * Eigen::Vector4d(0, -4, 1, 1)).head<3>()).norm() <
          1e-3);
    const int corner = FindControlPoint(*rig, kMouthCornerLeft);
    const Eigen::Vector3d expected_delta =
        world.topLeftCorner<3, 3>() * SyntheticMesh().targets[0].col(2).cast<double>();
    // The sparse target is in the mesh's (scaled) frame: its deltas scale with the node.
    const double s = normalized ? 8.0 : 1e-3;
    CHECK((rig->blendshapes[0].deltas.col(corner) - s * expected_delta).norm() < 1e-6);
    CHECK(rig->blendshapes[0].deltas.col(upper).isZero());
  }
}

// ---- glTF binary: meshopt ------------------------------------------------------------------

// The synthetic mesh with POSITION (float, stride 12 → padded 16) and the indices
// meshopt-compressed into buffer 0, the uncompressed data in a fallback buffer 1 without
// bytes, as gltfpack writes them.
std::vector<std::uint8_t> MeshoptSyntheticGlb(const char* index_mode) {
  const PlainMesh mesh = SyntheticMesh();
  std::vector<std::uint8_t> plain;
  Json doc = testing::PlainMeshDoc(mesh, SyntheticNodes(), &plain);
  // Positions padded to stride 16.
  std::vector<float> padded;
  for (Eigen::Index v = 0; v < mesh.positions.cols(); ++v) {
    for (int c = 0; c < 3; ++c) padded.push_back(mesh.positions(c, v));
    padded.push_back(0.0f);
  }
  const std::size_t n = static_cast<std::size_t>(mesh.positions.cols());
  std::vector<std::uint8_t> vbuf(meshopt_encodeVertexBufferBound(n, 16));
  vbuf.resize(meshopt_encodeVertexBuffer(vbuf.data(), vbuf.size(), padded.data(), n, 16));
  std::vector<std::uint8_t> ibuf(meshopt_encodeIndexBufferBound(mesh.indices.size(), n));
  if (std::string(index_mode) == "TRIANGLES") {
    ibuf.resize(meshopt_encodeIndexBuffer(ibuf.data(), ibuf.size(), mesh.indices.data(),
                                          mesh.indices.size()));
  } else {
    ibuf.resize(meshopt_encodeIndexSequence(ibuf.data(), ibuf.size(), mesh.indices.data(),
                                            mesh.indices.size()));
  }
  std::vector<std::uint8_t> bin = plain;  // the targets stay uncompressed in buffer 0
  while (bin.size() % 4 != 0) bin.push_back(0);
  const std::size_t voff = bin.size();
  bin.insert(bin.end(), vbuf.begin(), vbuf.end());
  while (bin.size() % 4 != 0) bin.push_back(0);
  const std::size_t ioff = bin.size();
  bin.insert(bin.end(), ibuf.begin(), ibuf.end());
  doc["bufferViews"].push_back({{"buffer", 1},
                                {"byteOffset", 0},
                                {"byteLength", n * 16},
                                {"byteStride", 16},
                                {"extensions",
                                 {{"EXT_meshopt_compression",
                                   {{"buffer", 0},
                                    {"byteOffset", voff},
                                    {"byteLength", vbuf.size()},
                                    {"byteStride", 16},
                                    {"mode", "ATTRIBUTES"},
                                    {"count", n}}}}}});
  doc["accessors"][0]["bufferView"] = doc["bufferViews"].size() - 1;
  doc["bufferViews"].push_back({{"buffer", 1},
                                {"byteOffset", n * 16},
                                {"byteLength", mesh.indices.size() * 4},
                                {"extensions",
                                 {{"EXT_meshopt_compression",
                                   {{"buffer", 0},
                                    {"byteOffset", ioff},
                                    {"byteLength", ibuf.size()},
                                    {"byteStride", 4},
                                    {"mode", index_mode},
                                    {"count", mesh.indices.size()}}}}}});
  const std::size_t index_accessor =
      doc["meshes"][0]["primitives"][0]["indices"].get<std::size_t>();
  doc["accessors"][index_accessor]["bufferView"] = doc["bufferViews"].size() - 1;
  doc["buffers"] =
      Json::array({{{"byteLength", bin.size()}},
                   {{"byteLength", n * 16 + mesh.indices.size() * 4},
                    {"extensions", {{"EXT_meshopt_compression", {{"fallback", true}}}}}}});
  doc["extensionsUsed"] = {"EXT_meshopt_compression"};
  doc["extensionsRequired"] = {"EXT_meshopt_compression"};
  return testing::PackGlb(doc, bin);
}

TEST_CASE("rig_io: EXT_meshopt_compression ATTRIBUTES, TRIANGLES and INDICES", "[rig_io]") {
  for (const char* mode : {"TRIANGLES", "INDICES"}) {
    INFO(mode);
    const std::vector<std::uint8_t> glb = MeshoptSyntheticGlb(mode);
    Result<Rig> rig = LoadGltfRig(Bytes(glb), SyntheticSpec());
    REQUIRE(rig.has_value());
    CheckSyntheticRig(*rig);
    Result<GltfPrimitiveData> prim = ReadGltfPrimitive(Bytes(glb), 0, 0);
    REQUIRE(prim.has_value());
    CHECK(prim->positions.isApprox(SyntheticMesh().positions));
    // meshopt may rotate a triangle's vertices (keeping its winding) in TRIANGLES mode.
    const auto canonical = [](std::vector<std::uint32_t> v) {
      for (std::size_t t = 0; t + 2 < v.size(); t += 3) {
        while (v[t] > v[t + 1] || v[t] > v[t + 2]) std::rotate(&v[t], &v[t + 1], &v[t + 3]);
      }
      return v;
    };
    CHECK(canonical(prim->indices) == canonical(SyntheticMesh().indices));
  }
}

// ---- malformed GLBs -------------------------------------------------------------------------

struct GlbParts {
  Json doc;
  std::vector<std::uint8_t> bin;
};

GlbParts SyntheticParts() {
  GlbParts parts;
  parts.doc = testing::PlainMeshDoc(SyntheticMesh(), SyntheticNodes(), &parts.bin);
  parts.doc["buffers"] = Json::array({{{"byteLength", parts.bin.size()}}});
  return parts;
}

Status LoadError(const std::vector<std::uint8_t>& glb, const GltfRigSpec& spec = SyntheticSpec()) {
  Result<Rig> r = LoadGltfRig(Bytes(glb), spec);
  if (r.has_value()) return Status::Ok();
  return r.error();
}

Status MutatedError(const std::function<void(Json&)>& f) {
  GlbParts parts = SyntheticParts();
  f(parts.doc);
  return LoadError(testing::PackGlb(parts.doc, parts.bin));
}

TEST_CASE("rig_io: malformed GLB containers", "[rig_io]") {
  const std::vector<std::uint8_t> good = testing::WritePlainGlb(SyntheticMesh(), SyntheticNodes());
  REQUIRE(LoadError(good).ok());
  SECTION("not glTF") {
    const std::string json = "{\"asset\":{}}";
    const std::vector<std::uint8_t> text(json.begin(), json.end());
    CHECK(LoadError(text).code() == StatusCode::kInvalidArgument);
    CHECK_THAT(LoadError(text).message(), Catch::Contains("not a glTF"));
    CHECK(LoadError({}).code() == StatusCode::kInvalidArgument);
  }
  SECTION("truncated anywhere") {
    for (std::size_t n : {std::size_t{4}, std::size_t{11}, std::size_t{12}, std::size_t{19},
                          std::size_t{40}, good.size() / 2, good.size() - 1}) {
      INFO("size " << n);
      const std::vector<std::uint8_t> cut(good.begin(), good.begin() + static_cast<long>(n));
      CHECK(LoadError(cut).code() == StatusCode::kDataLoss);
    }
  }
  SECTION("bad chunk lengths") {
    std::vector<std::uint8_t> bad = good;
    bad[12] = 0xFF;  // JSON chunk length low byte
    bad[13] = 0xFF;
    CHECK(LoadError(bad).code() == StatusCode::kDataLoss);
    bad = good;
    bad[16] = 'X';  // JSON chunk type
    CHECK(LoadError(bad).code() == StatusCode::kDataLoss);
    bad = good;
    bad[4] = 1;  // version 1
    CHECK(LoadError(bad).code() == StatusCode::kUnimplemented);
  }
  SECTION("JSON chunk is not JSON") {
    GlbParts parts = SyntheticParts();
    std::vector<std::uint8_t> glb = testing::PackGlb(parts.doc, parts.bin);
    glb[20] = '#';
    CHECK(LoadError(glb).code() == StatusCode::kInvalidArgument);
  }
  SECTION("buffer longer than the BIN chunk") {
    CHECK(MutatedError([](Json& d) { d["buffers"][0]["byteLength"] = 1 << 20; }).code() ==
          StatusCode::kDataLoss);
  }
  SECTION("buffer view past its buffer") {
    CHECK(MutatedError([](Json& d) { d["bufferViews"][0]["byteOffset"] = 1 << 20; }).code() ==
          StatusCode::kDataLoss);
  }
}

TEST_CASE("rig_io: malformed glTF content gives specific errors", "[rig_io]") {
  CHECK(MutatedError([](Json& d) {
          d["extensionsRequired"] = {"KHR_draco_mesh_compression", "KHR_texture_basisu", "EXT_foo"};
        })
            .message()
            .find("KHR_draco_mesh_compression, EXT_foo") != std::string::npos);
  CHECK(MutatedError([](Json& d) {
          d["extensionsRequired"] = {"KHR_draco_mesh_compression"};
        }).code() == StatusCode::kUnimplemented);
  CHECK(MutatedError([](Json& d) {
          d["extensionsRequired"] = {"KHR_texture_basisu", "KHR_materials_unlit"};
        }).ok());
  CHECK(MutatedError([](Json& d) { d["asset"]["version"] = "1.0"; }).code() ==
        StatusCode::kUnimplemented);
  // Index out of range.
  CHECK(MutatedError([](Json& d) {
          d["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = 99;
        }).field() == "accessors[99]");
  CHECK(MutatedError([](Json& d) { d["accessors"][0]["bufferView"] = 42; }).field() ==
        "bufferViews[42]");
  CHECK(MutatedError([](Json& d) { d["bufferViews"][0]["buffer"] = 3; }).field() ==
        "bufferViews[0].buffers[3]");
  CHECK(MutatedError([](Json& d) {
          d["nodes"][0]["children"] = {1, 3, 99};
        }).code() == StatusCode::kInvalidArgument);
  CHECK(MutatedError([](Json& d) {
          d["nodes"][1]["children"] = {2, 3};
        })
            .message()
            .find("two parents") != std::string::npos);
  CHECK(MutatedError([](Json& d) { d["nodes"][2]["children"] = {0}; }).message().find("cycle") !=
        std::string::npos);
  CHECK(MutatedError([](Json& d) { d["nodes"][0]["children"] = {0}; }).code() ==
        StatusCode::kInvalidArgument);
  // Accessor count past its view; wrong types.
  CHECK(MutatedError([](Json& d) { d["accessors"][0]["count"] = 1000; }).field() ==
        "accessors[0].count");
  CHECK(MutatedError([](Json& d) { d["accessors"][0]["count"] = -1; }).field() ==
        "accessors[0].count");
  CHECK(MutatedError([](Json& d) { d["accessors"][0]["componentType"] = 5130; }).field() ==
        "accessors[0].componentType");
  CHECK(MutatedError([](Json& d) { d["accessors"][0]["type"] = "VEC2"; }).field() ==
        "accessors[0].type");
  // Target count mismatch (a target with fewer vertices than the mesh).
  CHECK(MutatedError([](Json& d) { d["accessors"][1]["count"] = 4; }).message().find("vertices") !=
        std::string::npos);
  // Names: missing, too few, not strings, duplicates after the _L → Left mapping.
  CHECK(MutatedError([](Json& d) { d["meshes"][0].erase("extras"); }).field() ==
        "meshes[0].extras.targetNames");
  CHECK(MutatedError([](Json& d) { d["meshes"][0]["extras"]["targetNames"] = {"a"}; }).field() ==
        "meshes[0].extras.targetNames");
  CHECK(MutatedError([](Json& d) {
          d["meshes"][0]["extras"]["targetNames"] = {"a", 3};
        }).field() == "meshes[0].extras.targetNames[1]");
  CHECK(MutatedError([](Json& d) {
          d["meshes"][0]["extras"]["targetNames"] = {"mouthSmile_L", "mouthSmileLeft"};
        })
            .message()
            .find("duplicate") != std::string::npos);
  // Non-finite numbers in transforms.
  CHECK(MutatedError([](Json& d) {
          d["nodes"][0]["translation"] = {0.0, std::numeric_limits<double>::infinity(), 0.0};
        }).field() == "nodes[0].translation");
  CHECK(MutatedError([](Json& d) {
          d["nodes"][0]["rotation"] = {0, 0, 0, 0};
        }).field() == "nodes[0].rotation");
  CHECK(MutatedError([](Json& d) {
          d["nodes"][1]["matrix"] = {1, 2, 3};
        }).field() == "nodes[1].matrix");
  // Buffers with a uri are not read.
  CHECK(MutatedError([](Json& d) { d["buffers"][0]["uri"] = "x.bin"; }).code() ==
        StatusCode::kUnimplemented);
}

TEST_CASE("rig_io: non-finite vertex data are rejected", "[rig_io]") {
  PlainMesh mesh = SyntheticMesh();
  mesh.positions(1, 0) = std::numeric_limits<float>::infinity();
  const std::vector<std::uint8_t> glb = testing::WritePlainGlb(mesh, SyntheticNodes());
  const Status s = LoadError(glb);
  CHECK(s.code() == StatusCode::kInvalidArgument);
  CHECK_THAT(s.message(), Catch::Contains("not finite"));
}

TEST_CASE("rig_io: landmark errors", "[rig_io]") {
  const std::vector<std::uint8_t> glb = testing::WritePlainGlb(SyntheticMesh(), SyntheticNodes());
  GltfRigSpec spec = SyntheticSpec();
  spec.upper_lip = *ParseLandmarkRef("5");
  CHECK(LoadError(glb, spec).field() == "landmarks.upper_lip");
  CHECK_THAT(LoadError(glb, spec).message(), Catch::Contains("out of range"));
  spec = SyntheticSpec();
  spec.pupil_left = *ParseLandmarkRef("node:nobody");
  CHECK(LoadError(glb, spec).code() == StatusCode::kNotFound);
  spec = SyntheticSpec();
  spec.mesh = 3;
  CHECK(LoadError(glb, spec).field() == "meshes[3]");
  spec = SyntheticSpec();
  spec.primitive = 2;
  CHECK(LoadError(glb, spec).code() == StatusCode::kInvalidArgument);
  spec = SyntheticSpec();
  spec.extra_points = {{"upper_lip", *ParseLandmarkRef("1")}};
  CHECK(LoadError(glb, spec).code() == StatusCode::kInvalidArgument);
  // Both pupils at one node: the rig is valid, the features are not.
  spec = SyntheticSpec();
  spec.pupil_right = spec.pupil_left;
  Result<Rig> rig = LoadGltfRig(Bytes(glb), spec);
  REQUIRE(rig.has_value());
  CHECK_FALSE(RigFeatures(*rig, Eigen::VectorXd::Zero(2)).has_value());
}

TEST_CASE("rig_io: malformed meshopt data", "[rig_io]") {
  const std::vector<std::uint8_t> good = MeshoptSyntheticGlb("TRIANGLES");
  REQUIRE(LoadError(good).ok());
  // Re-pack with a mutated document.
  const auto mutate = [&](const std::function<void(Json&)>& f) {
    const std::uint32_t json_length =
        static_cast<std::uint32_t>(good[12] | good[13] << 8 | good[14] << 16 | good[15] << 24);
    Json doc = Json::parse(good.begin() + 20, good.begin() + 20 + json_length);
    const std::vector<std::uint8_t> bin(good.begin() + 28 + json_length, good.end());
    f(doc);
    Result<GltfPrimitiveData> r = ReadGltfPrimitive(testing::PackGlb(doc, bin), 0, 0);
    return r.has_value() ? Status::Ok() : r.error();
  };
  const std::size_t pos_view = 4;  // appended after the plain views (positions, 2 targets, indices)
  const auto ext = [&](Json& d, std::size_t view) -> Json& {
    return d["bufferViews"][view]["extensions"]["EXT_meshopt_compression"];
  };
  CHECK(mutate([](Json&) {}).ok());
  CHECK(mutate([&](Json& d) { ext(d, pos_view)["byteStride"] = 6; }).code() ==
        StatusCode::kInvalidArgument);
  CHECK(mutate([&](Json& d) { ext(d, pos_view)["byteStride"] = 1024; }).code() ==
        StatusCode::kInvalidArgument);
  CHECK(mutate([&](Json& d) { ext(d, pos_view)["mode"] = "WAVELET"; }).code() ==
        StatusCode::kUnimplemented);
  CHECK(mutate([&](Json& d) { ext(d, pos_view)["filter"] = "QUATERNION"; }).code() ==
        StatusCode::kInvalidArgument);  // needs stride 8
  CHECK(mutate([&](Json& d) { ext(d, pos_view)["filter"] = "FANCY"; }).code() ==
        StatusCode::kUnimplemented);
  CHECK(mutate([&](Json& d) { ext(d, pos_view)["byteLength"] = 5; }).code() ==
        StatusCode::kDataLoss);  // truncated compressed stream
  CHECK(mutate([&](Json& d) { ext(d, pos_view)["byteOffset"] = 1 << 24; }).code() ==
        StatusCode::kDataLoss);
  CHECK(mutate([&](Json& d) { ext(d, pos_view)["count"] = 1 << 20; }).code() ==
        StatusCode::kInvalidArgument);  // more than the view holds
  CHECK(mutate([&](Json& d) { ext(d, pos_view + 1)["count"] = 8; }).code() ==
        StatusCode::kInvalidArgument);  // TRIANGLES count not a multiple of 3
  CHECK(mutate([&](Json& d) { ext(d, pos_view + 1)["byteStride"] = 3; }).code() ==
        StatusCode::kInvalidArgument);
  CHECK(mutate([&](Json& d) { d["bufferViews"][pos_view].erase("extensions"); }).code() ==
        StatusCode::kInvalidArgument);  // reads the fallback buffer, which has no bytes
  // The decoded-size cap.
  {
    const std::uint32_t json_length =
        static_cast<std::uint32_t>(good[12] | good[13] << 8 | good[14] << 16 | good[15] << 24);
    (void)json_length;
    GltfLoadOptions options;
    options.max_decoded_bytes = 16;
    Result<GltfPrimitiveData> r = ReadGltfPrimitive(Bytes(good), 0, 0, options);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code() == StatusCode::kResourceExhausted);
  }
}

TEST_CASE("rig_io: random byte flips never crash the GLB loader", "[rig_io]") {
  const std::vector<std::uint8_t> good = MeshoptSyntheticGlb("TRIANGLES");
  std::uint64_t state = 12345;
  const auto next = [&] {
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return state >> 33;
  };
  int ok = 0;
  for (int trial = 0; trial < 3000; ++trial) {
    std::vector<std::uint8_t> bad = good;
    const int flips = 1 + static_cast<int>(next() % 4);
    for (int f = 0; f < flips; ++f) {
      bad[next() % bad.size()] = static_cast<std::uint8_t>(next());
    }
    if (next() % 8 == 0) bad.resize(next() % bad.size());
    Result<Rig> r = LoadGltfRig(Bytes(bad), SyntheticSpec());
    if (r.has_value()) {
      ++ok;
      CHECK(ValidateRig(*r).ok());
    } else {
      CHECK_FALSE(r.error().message().empty());
    }
    (void)ReadGltfPrimitive(Bytes(bad), 0, 0);
  }
  SUCCEED("loaded " << ok << " of 3000 mutated files");
}

}  // namespace
}  // namespace smiled

namespace smiled {
namespace {

TEST_CASE("rig_io: CompactRigOptions tighten the compact form (issue 14)", "[rig_io]") {
  CompactRigOptions strict;
  strict.reject_unknown_fields = true;
  strict.min_name_length = 1;
  strict.max_name_length = 8;
  strict.max_blendshape_name_length = 14;
  strict.min_blendshapes = 1;
  strict.max_blendshapes = 2;
  REQUIRE(strict.Validate().ok());
  REQUIRE(ParseCompactRig(SmallCompactRig(), strict));
  // The defaults ignore unknown members; strict options name the first one.
  Json doc = Json::parse(SmallCompactRig());
  doc["bogus"] = 1;
  CHECK(ParseCompactRig(doc.dump()));
  CHECK(ParseCompactRig(doc.dump(), strict).error().field() == "bogus");
  doc = Json::parse(SmallCompactRig());
  doc["blendshapes"][1]["extra"] = true;
  CHECK(ParseCompactRig(doc.dump(), strict).error().field() == "blendshapes[1].extra");
  doc = Json::parse(SmallCompactRig());
  doc["correctives"][0]["extra"] = true;
  CHECK(ParseCompactRig(doc.dump(), strict).error().field() == "correctives[0].extra");
  doc = Json::parse(SmallCompactRig());
  doc["frame"] = "annotations are known fields";
  CHECK(ParseCompactRig(doc.dump(), strict));
  // Lengths and counts.
  doc = Json::parse(SmallCompactRig());
  doc["name"] = "much-too-long";
  CHECK(ParseCompactRig(doc.dump(), strict).error().field() == "name");
  doc["name"] = "";
  CHECK(ParseCompactRig(doc.dump(), strict).error().field() == "name");
  CHECK(ParseCompactRig(doc.dump()));  // empty is fine by default
  doc = Json::parse(SmallCompactRig());
  doc["blendshapes"][0]["name"] = "aVeryLongShapeName";
  CHECK(ParseCompactRig(doc.dump(), strict).error().field() == "blendshapes[0].name");
  doc = Json::parse(SmallCompactRig());
  doc["blendshapes"] = Json::array();
  doc.erase("correctives");
  CHECK(ParseCompactRig(doc.dump(), strict).error().field() == "blendshapes");
  doc.erase("blendshapes");
  CHECK(ParseCompactRig(doc.dump()).error().message() == "is required");
  // Lengths count characters (code points), as the contract's maxLength does, not bytes:
  // eight two-byte characters fit max_name_length = 8, nine do not (probe2).
  CHECK(NameLength("\xC3\xA9t\xC3\xA9") == 3);
  doc = Json::parse(SmallCompactRig());
  std::string e8;
  for (int i = 0; i < 8; ++i) e8 += "\xC3\xA9";
  doc["name"] = e8;
  CHECK(ParseCompactRig(doc.dump(), strict));
  doc["name"] = e8 + "\xC3\xA9";
  CHECK(ParseCompactRig(doc.dump(), strict).error().field() == "name");
  doc = Json::parse(SmallCompactRig());
  doc.erase("correctives");                               // they name the shapes
  doc["blendshapes"][0]["name"] = e8 + e8.substr(0, 12);  // 14 characters, 28 bytes
  CHECK(ParseCompactRig(doc.dump(), strict));
  doc["blendshapes"][0]["name"] = e8 + e8.substr(0, 14);  // 15 characters
  CHECK(ParseCompactRig(doc.dump(), strict).error().field() == "blendshapes[0].name");
  // Options that contradict themselves or core's limits are refused.
  CompactRigOptions bad;
  bad.min_name_length = 9;
  bad.max_name_length = 8;
  CHECK_FALSE(bad.Validate().ok());
  CHECK_FALSE(ParseCompactRig(SmallCompactRig(), bad));
  bad = {};
  bad.max_blendshapes = kMaxRigBlendshapes + 1;
  CHECK_FALSE(bad.Validate().ok());
}

TEST_CASE("rig_io: CompactRigFromJson reads a parsed value like the text (issue 14)", "[rig_io]") {
  const nlohmann::json value = nlohmann::json::parse(SmallCompactRig());
  Result<Rig> from_value = CompactRigFromJson(value);
  // nlohmann::json sorts keys: the same rig as the text of its own dump.
  Result<Rig> from_text = ParseCompactRig(value.dump());
  REQUIRE(from_value);
  REQUIRE(from_text);
  CHECK(WriteCompactRig(*from_value) == WriteCompactRig(*from_text));
  CHECK_FALSE(CompactRigFromJson(nlohmann::json::array()));
}

TEST_CASE("rig_io: InspectGlb reads meshes and the scene name (issue 14)", "[rig_io]") {
  Json doc = {
      {"asset", {{"version", "2.0"}}},
      {"scene", 1},
      {"scenes", Json::array({{{"name", "first"}}, {{"name", "Face scene"}}})},
      {"meshes",
       Json::array(
           {{{"name", "body"}, {"primitives", Json::array({Json::object()})}},
            {{"name", "head"},
             {"primitives",
              Json::array({{{"targets", Json::array({Json::object(), Json::object()})}}})}}})}};
  const std::vector<std::uint8_t> glb = testing::PackGlb(doc, {});
  Result<GlbInfo> info = InspectGlb(glb);
  REQUIRE(info);
  CHECK(info->scene_name == "Face scene");
  REQUIRE(info->meshes.size() == 2);
  CHECK(info->meshes[0].name == "body");
  CHECK(info->meshes[0].primitives == 1);
  CHECK(info->meshes[0].morph_targets == 0);
  CHECK(info->meshes[1].morph_targets == 2);
  CHECK(info->first_morph_mesh == 1);
  doc.erase("scenes");
  doc["meshes"][1]["primitives"][0].erase("targets");
  info = InspectGlb(testing::PackGlb(doc, {}));
  REQUIRE(info);
  CHECK(info->scene_name.empty());
  CHECK(info->first_morph_mesh == -1);
  // The container errors of LoadGltfRig.
  std::vector<std::uint8_t> truncated = glb;
  truncated.resize(16);
  CHECK(InspectGlb(truncated).error().code() == StatusCode::kDataLoss);
  const std::string text = "not a glb at all";
  CHECK(InspectGlb(std::span<const std::uint8_t>(reinterpret_cast<const std::uint8_t*>(text.data()),
                                                 text.size()))
            .error()
            .code() == StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace smiled
