// The rig answers written as text (server/api/rig_solve.h, SolutionWriter; issue 17, "A
// cheaper runtime call"): byte for byte what dumping the document built by SolutionJson
// gives (the oracle: nlohmann::json's own object and dump), for names whose byte order is
// not the rig's order, names that need escaping, awkward numbers, with and without the
// optional members. SpliceMember replaces only a member of the object's top level.
#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "server/api/api_util.h"
#include "server/api/rig_solve.h"
#include "smiled/rig.h"

using namespace smiled;
using namespace smiled::server;
using namespace smiled::server::rig_api;
using nlohmann::json;

namespace {

Rig NamedRig(const std::vector<std::string>& names) {
  Rig rig;
  for (const std::string& n : names) rig.blendshapes.push_back(Blendshape{n, n, {}});
  return rig;
}

// The oracle: SolutionJson's document with `extra` merged in, dumped as JsonReply does.
std::string Expected(const Rig& rig, SolvedPoint p, const json& extra) {
  json doc = SolutionJson(rig, std::move(p));
  doc.update(extra);
  return JsonText(doc);
}

}  // namespace

TEST_CASE("rig_solve: SolutionWriter writes the bytes of SolutionJson's dump", "[rig_solve]") {
  // Byte order differs from the rig's order (upper case first, a prefix, escapes, UTF-8).
  const Rig rig = NamedRig({"mouthSmileLeft", "jawOpen", "Zed", "jaw", "a\"quote\\", "tab\tname",
                            "\xc3\xa9t\xc3\xa9", "mouthSmile", "_under"});
  const auto n = static_cast<Eigen::Index>(rig.blendshapes.size());
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<std::vector<double>> weight_sets = {
      {0.0, 1.0, 0.1, 1e-300, -0.0, 0.30000000000000004, 123456789012345678.0, 5e-5, 1.0 / 3},
      {0.5, 0.25, 0.125, 2.5e-7, 1e16, 1e15, 0.999999999999, 7.0, 0.0},
      {nan, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0}};
  auto shapes_a = std::make_shared<const std::vector<std::string>>(
      std::vector<std::string>{"jawOpen", "mouthSmileLeft", "a\"quote\\"});
  auto shapes_b = std::make_shared<const std::vector<std::string>>(std::vector<std::string>{});
  SolutionWriter writer(rig);
  for (const auto& w : weight_sets) {
    for (int variant = 0; variant < 4; ++variant) {
      SolvedPoint p;
      p.weights = Eigen::Map<const Eigen::VectorXd>(w.data(), n);
      p.achieved = FeatureVector(12.5, 0.4, 0.01 * variant);
      p.achieved_right =
          variant % 2 == 0 ? FeatureVector(12.25, 0.4, 0.0) : FeatureVector::Constant(nan);
      p.shapes = variant == 3 ? nullptr : (variant == 1 ? shapes_b : shapes_a);
      p.shape_set = variant == 2 ? "" : "smile";
      p.residual = variant == 0 ? nan : 1e-9 * variant;
      p.reachable = variant != 1;
      p.iterations = 3 * variant;
      p.termination = "converged";
      json extra = {{"point", {{"lip_corner_angle", 1.5}}}};
      if (variant != 2) {
        extra["confidence"] = 0.95;
        extra["quality"] = {{"mean", 0.5}, {"sd", 0.125}};
      }
      std::string written;
      writer.Append(p, extra, &written);
      CHECK(written == Expected(rig, p, extra));
    }
  }
}

TEST_CASE("rig_solve: SolutionWriter with a rig of one shape and of none", "[rig_solve]") {
  for (const std::vector<std::string>& names :
       {std::vector<std::string>{"only"}, std::vector<std::string>{}}) {
    const Rig rig = NamedRig(names);
    SolvedPoint p;
    p.weights = Eigen::VectorXd::Constant(static_cast<Eigen::Index>(names.size()), 0.75);
    p.termination = "converged";
    SolutionWriter writer(rig);
    std::string written;
    writer.Append(p, json::object(), &written);
    CHECK(written == Expected(rig, p, json::object()));
  }
}

TEST_CASE("rig_solve: SpliceMember replaces a top-level member only", "[rig_solve]") {
  const json doc = {{"a", {{"smiles", nullptr}}},
                    {"b", "\"smiles\":null"},
                    {"c", json::array({json::object({{"smiles", nullptr}})})},
                    {"smiles", nullptr},
                    {"z", nullptr}};
  std::string text = JsonText(doc);
  REQUIRE(SpliceMember(&text, "smiles", "[1,2]"));
  json expected = doc;
  expected["smiles"] = {1, 2};
  CHECK(text == JsonText(expected));

  std::string nested = JsonText(json{{"a", {{"smiles", nullptr}}}, {"b", "\"smiles\":null"}});
  const std::string before = nested;
  CHECK_FALSE(SpliceMember(&nested, "smiles", "[]"));
  CHECK(nested == before);
  std::string prefix = JsonText(json{{"smile", nullptr}, {"smiles_x", nullptr}});
  CHECK_FALSE(SpliceMember(&prefix, "smiles", "[]"));
}
