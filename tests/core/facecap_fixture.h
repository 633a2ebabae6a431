// tests/core/facecap_fixture.h — the shared facecap rig (../shared/rigs, read from
// $SMILED_RIGS_DIR) for the tests that need it: the compact JSON rig, the GLB (meshopt +
// quantised) through the landmarks file, and the demo model's smiles per level
// (tests/data/demo_level_points.json). A test file using it has "facecap" in its name, so
// CTest reports SKIPPED when the rigs are absent. Header-only, like region_fixture.h.
#ifndef SMILED_TESTS_CORE_FACECAP_FIXTURE_H_
#define SMILED_TESTS_CORE_FACECAP_FIXTURE_H_

#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "smiled/features.h"
#include "smiled/rig.h"
#include "smiled/rig_io.h"

namespace smiled::test {

inline std::string RigsDir() {
  const char* dir = std::getenv("SMILED_RIGS_DIR");
  return dir != nullptr ? dir : "";
}

inline std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  REQUIRE(in.good());
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

inline std::vector<std::uint8_t> ReadBytes(const std::string& path) {
  const std::string s = ReadFile(path);
  return std::vector<std::uint8_t>(s.begin(), s.end());
}

inline const Rig& JsonRig() {
  static const Rig rig = [] {
    Result<Rig> r = ParseCompactRig(ReadFile(RigsDir() + "/facecap.rig.json"));
    REQUIRE(r.has_value());
    return *r;
  }();
  return rig;
}

inline nlohmann::json Landmarks() {
  return nlohmann::json::parse(ReadFile(RigsDir() + "/facecap.landmarks.json"));
}

// rig_to_gltf_scene_matrix_row_major of the landmarks file.
inline Eigen::Matrix4d RigToScene() {
  const nlohmann::json m = Landmarks()["frame"]["rig_to_gltf_scene_matrix_row_major"];
  Eigen::Matrix4d out;
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c)
      out(r, c) = m[static_cast<std::size_t>(r)][static_cast<std::size_t>(c)].get<double>();
  }
  return out;
}

inline std::string PointText(const Eigen::Vector3d& p) {
  std::ostringstream s;
  s.precision(17);
  s << p.x() << "," << p.y() << "," << p.z();
  return s.str();
}

// The landmark spec of facecap.landmarks.json; pupils as world points (the JSON-frame
// points mapped by rig_to_gltf_scene) or as node origins.
inline GltfRigSpec FacecapSpec(bool pupils_as_nodes) {
  const nlohmann::json lm = Landmarks()["landmarks"];
  GltfRigSpec spec;
  spec.mesh = Landmarks()["mesh"]["index"].get<int>();
  spec.name = "facecap";
  spec.upper_lip = *ParseLandmarkRef(std::to_string(lm["upper_lip"].get<int>()));
  spec.lower_lip = *ParseLandmarkRef(std::to_string(lm["lower_lip"].get<int>()));
  spec.mouth_corner_left = *ParseLandmarkRef(std::to_string(lm["mouth_corner_left"].get<int>()));
  spec.mouth_corner_right = *ParseLandmarkRef(std::to_string(lm["mouth_corner_right"].get<int>()));
  if (pupils_as_nodes) {
    spec.pupil_left =
        *ParseLandmarkRef("node:" + lm["pupil_left"]["gltf_pivot_node"].get<std::string>());
    spec.pupil_right =
        *ParseLandmarkRef("node:" + lm["pupil_right"]["gltf_pivot_node"].get<std::string>());
  } else {
    const Eigen::Matrix4d m = RigToScene();
    for (auto [name, ref] :
         {std::pair{"pupil_left", &spec.pupil_left}, std::pair{"pupil_right", &spec.pupil_right}}) {
      const nlohmann::json& p = lm[name]["point"];
      const Eigen::Vector4d q(p[0].get<double>(), p[1].get<double>(), p[2].get<double>(), 1.0);
      *ref = *ParseLandmarkRef(PointText((m * q).head<3>()));
    }
  }
  spec.extra_points = {
      {"upper_lip_outer", *ParseLandmarkRef(std::to_string(lm["upper_lip_outer"].get<int>()))},
      {"lower_lip_outer", *ParseLandmarkRef(std::to_string(lm["lower_lip_outer"].get<int>()))}};
  return spec;
}

inline const std::vector<std::uint8_t>& GlbBytes() {
  static const std::vector<std::uint8_t> bytes = ReadBytes(RigsDir() + "/facecap.glb");
  return bytes;
}

inline const Rig& GlbRig() {
  static const Rig rig = [] {
    Result<Rig> r = LoadGltfRig(GlbBytes(), FacecapSpec(false));
    if (!r) FAIL(r.error().ToString());
    return *r;
  }();
  return rig;
}

// The demo model's smiles per level (tests/data/demo_level_points.json, from GET /v1/smiles
// of `smiled serve --demo`).
inline std::vector<std::pair<std::string, std::vector<FeatureVector>>> DemoLevelPoints() {
  const nlohmann::json j = nlohmann::json::parse(
      ReadFile(std::string(SMILED_TEST_DATA_DIR) + "/demo_level_points.json"));
  std::vector<std::pair<std::string, std::vector<FeatureVector>>> out;
  for (const char* level : {"None", "Low", "Medium", "High"}) {
    std::vector<FeatureVector> points;
    for (const nlohmann::json& p : j["levels"][level]) {
      points.emplace_back(p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
    }
    REQUIRE(!points.empty());
    out.emplace_back(level, std::move(points));
  }
  return out;
}

}  // namespace smiled::test

#endif  // SMILED_TESTS_CORE_FACECAP_FIXTURE_H_
