// The rig answers written as text (server/api/rig_solve.h, SolutionWriter; issue 17, "A
// cheaper runtime call"): byte for byte what dumping the contract's RigSolution document gives
// (the oracle: the document built with nlohmann::json's own object and dumped by it), for
// names whose byte order is not the rig's order, names that need escaping, awkward numbers,
// with and without the optional members. JsonObjectWith places its member by key order.
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "server/api/api_util.h"
#include "server/api/rig_solve.h"
#include "server/model/model_json.h"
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

// The oracle: the contract's RigSolution of `p` (with the GET smiles members of `sample`)
// as a document, dumped as JsonReply does.
std::string Expected(const Rig& rig, const SolvedPoint& p, const SampleMembers* sample) {
  json doc = {{"achieved", FeaturesToJson(p.achieved.data())},
              {"residual", p.residual},
              {"reachable", p.reachable},
              {"iterations", p.iterations},
              {"termination", std::string(p.termination)}};
  if (p.achieved_right.allFinite()) doc["achieved_right"] = FeaturesToJson(p.achieved_right.data());
  if (!p.shape_set.empty()) doc["shape_set"] = std::string(p.shape_set);
  json weights = json::object();
  for (std::size_t b = 0; b < rig.blendshapes.size(); ++b) {
    weights[rig.blendshapes[b].name] = p.weights(static_cast<Eigen::Index>(b));
  }
  doc["weights"] = std::move(weights);
  if (p.shapes) doc["shapes"] = *p.shapes;
  if (sample != nullptr) {
    doc["point"] = FeaturesToJson(sample->point.data());
    if (sample->scored) {
      doc["confidence"] = sample->confidence;
      doc["quality"] = {{"mean", sample->quality_mean}, {"sd", sample->quality_sd}};
    }
  }
  return JsonText(doc);
}

}  // namespace

TEST_CASE("rig_solve: SolutionWriter writes the bytes of the solution document's dump",
          "[rig_solve]") {
  // Byte order differs from the rig's order (upper case first, a prefix, escapes, UTF-8).
  const Rig rig =
      NamedRig({"mouthSmileLeft", "jawOpen", "Zed", "jaw", "a\"quote\\", "tab\tname",
                "\xc3\xa9t\xc3\xa9", "mouthSmile", "_under", "bad\xffutf8", "del\x7f", " sp/ace"});
  const auto n = static_cast<Eigen::Index>(rig.blendshapes.size());
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<std::vector<double>> weight_sets = {
      {0.0, 1.0, 0.1, 1e-300, -0.0, 0.30000000000000004, 123456789012345678.0, 5e-5, 1.0 / 3, -1.5,
       2.0, 1e-5},
      {0.5, 0.25, 0.125, 2.5e-7, 1e16, 1e15, 0.999999999999, 7.0, 0.0, 1e21, 1e-7, 1234.5},
      {nan, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -nan, 0.0, 1.0}};
  std::mt19937_64 rng(17);  // and random magnitudes from 1e-320 to 1e300, either sign
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::uniform_int_distribution<int> exponent(-1063, 997);
  for (int set = 0; set < 20; ++set) {
    std::vector<double> w(static_cast<std::size_t>(n));
    for (double& x : w) x = std::ldexp(unit(rng), exponent(rng));
    weight_sets.push_back(std::move(w));
  }
  auto shapes_a = std::make_shared<const std::vector<std::string>>(
      std::vector<std::string>{"jawOpen", "mouthSmileLeft", "a\"quote\\", "bad\xffutf8"});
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
      p.termination = variant == 3 ? "max_iterations" : "converged";
      SampleMembers sample;
      sample.point = FeatureVector(1.5, variant == 0 ? nan : 0.25, 1e-7 * variant);
      sample.scored = variant != 2;
      sample.confidence = variant == 1 ? nan : 0.95;
      sample.quality_mean = 0.5;
      sample.quality_sd = 0.125 * variant;
      const SampleMembers* none = nullptr;
      for (const SampleMembers* with : {none, static_cast<const SampleMembers*>(&sample)}) {
        std::string written = "x";  // appended to
        writer.Append(p, with, &written);
        CHECK(written == "x" + Expected(rig, p, with));
      }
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
    writer.Append(p, nullptr, &written);
    CHECK(written == Expected(rig, p, nullptr));
  }
}

TEST_CASE("rig_solve: JsonObjectWith places its member in key order", "[rig_solve]") {
  const json members = {{"a", {{"smiles", nullptr}}},
                        {"b", "\"smiles\":null"},
                        {"c", json::array({1.5, -0.0})},
                        {"smile", 1},
                        {"smiles_x", true},
                        {"z", nullptr}};
  const std::string raw = R"([{"q":1},2])";
  for (const char* key : {"smiles", "", "0", "a", "ab", "zz", "smile\t", "\xc3\xa9", "\xff"}) {
    for (const json& base : {members, json::object(), json{{"a", 1}}, json{{"~", 1}}}) {
      if (base.contains(key)) continue;  // the key must be a new member
      json expected = base;
      expected[key] = json::parse(raw);
      INFO(key << " in " << base.dump());
      CHECK(JsonObjectWith(base, key, raw) == JsonText(expected));
    }
  }
}
