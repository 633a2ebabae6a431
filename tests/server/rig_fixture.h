// tests/server/rig_fixture.h — the face the compact test rigs share: a symmetric mouth and
// pupils 6.5 cm apart (compact rig JSON, DESIGN §5), so each test writes only its shapes.
#ifndef SMILED_TESTS_SERVER_RIG_FIXTURE_H_
#define SMILED_TESTS_SERVER_RIG_FIXTURE_H_

#include <string>

#include <nlohmann/json.hpp>

namespace smiled::test {

inline nlohmann::json Vec3(double x, double y, double z) {
  return nlohmann::json::array({x, y, z});
}

// "control_points" of the shared test face.
inline nlohmann::json SymmetricFacePoints() {
  return {{"upper_lip", Vec3(0, -4.30, 0.5)},         {"lower_lip", Vec3(0, -4.32, 0.5)},
          {"mouth_corner_left", Vec3(2.3, -4.40, 0)}, {"mouth_corner_right", Vec3(-2.3, -4.40, 0)},
          {"pupil_left", Vec3(3.25, 2.6, 0)},         {"pupil_right", Vec3(-3.25, 2.6, 0)}};
}

// A compact rig on the shared face with three shapes (smile left and right, jawOpen): enough
// for the default smile solve of rig smiles and animations.
inline nlohmann::json ThreeShapeSmileRig(const std::string& name) {
  using nlohmann::json;
  return {
      {"name", name},
      {"units", "cm"},
      {"control_points", SymmetricFacePoints()},
      {"blendshapes", json::array({{{"name", "mouthSmileLeft"},
                                    {"deltas", {{"mouth_corner_left", Vec3(0.6, 0.9, -0.3)}}}},
                                   {{"name", "mouthSmileRight"},
                                    {"deltas", {{"mouth_corner_right", Vec3(-0.6, 0.9, -0.3)}}}},
                                   {{"name", "jawOpen"},
                                    {"deltas",
                                     {{"lower_lip", Vec3(0, -1.6, -0.4)},
                                      {"mouth_corner_left", Vec3(-0.1, -0.4, 0)},
                                      {"mouth_corner_right", Vec3(0.1, -0.4, 0)}}}}})}};
}

}  // namespace smiled::test

#endif  // SMILED_TESTS_SERVER_RIG_FIXTURE_H_
