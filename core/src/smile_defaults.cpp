// The default smile solve options (smiled/smile_defaults.h; issue 20, DESIGN §5).
#include "smiled/smile_defaults.h"

#include <algorithm>
#include <cctype>

#include "smiled/heap_bytes.h"

namespace smiled {
namespace {

std::string Lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

bool StartsWith(std::string_view s, std::string_view prefix) {
  return s.substr(0, prefix.size()) == prefix;
}

bool EndsWith(std::string_view s, std::string_view suffix) {
  return s.size() >= suffix.size() && s.substr(s.size() - suffix.size()) == suffix;
}

bool MovesFeaturePoints(const Rig& rig, const Eigen::Matrix3Xd& deltas) {
  for (std::string_view p : kRequiredPoints) {
    const int i = FindControlPoint(rig, p);
    if (i >= 0 && !deltas.col(i).isZero(0.0)) return true;
  }
  const int r = FindControlPoint(rig, kMouthCornerRight);
  return r >= 0 && !deltas.col(r).isZero(0.0);
}

bool MovesFeaturePoints(const Rig& rig, const Blendshape& b) {
  return MovesFeaturePoints(rig, b.deltas);
}

// Whether the fit can see shape b: it moves a feature point, alone or in a corrective.
bool Visible(const Rig& rig, int b) {
  if (MovesFeaturePoints(rig, rig.blendshapes[static_cast<std::size_t>(b)])) return true;
  return std::any_of(rig.correctives.begin(), rig.correctives.end(), [&](const auto& c) {
    return (c.shape_a == b || c.shape_b == b) && MovesFeaturePoints(rig, c.deltas);
  });
}

// Whether `wider` (a stage's shapes) adds a shape the fit can see to `narrower`'s. A stage
// that adds none reaches what the narrower one reaches, and its added shapes come back at
// their rest weight (solver.h): the same answer under a wider name (and a full solve more
// for a target neither reaches).
bool AddsVisibleShape(const Rig& rig, const std::vector<std::string>& narrower,
                      const std::vector<std::string>& wider) {
  for (const std::string& name : wider) {
    if (std::find(narrower.begin(), narrower.end(), name) != narrower.end()) continue;
    const int b = FindBlendshape(rig, name);
    if (b < 0 || Visible(rig, b)) return true;
  }
  return false;
}

}  // namespace

ShapeRole ClassifyShape(std::string_view name) {
  const std::string n = Lower(name);
  for (std::string_view s : kSmileShapes) {
    if (n == Lower(s)) return ShapeRole::kSmile;
  }
  for (std::string_view p :
       {"mouthfrown", "mouthpucker", "mouthfunnel", "mouthpress", "mouthroll", "mouthshrug"}) {
    if (StartsWith(n, p)) return ShapeRole::kAntagonist;
  }
  for (std::string_view p : {"brow", "eye", "nosesneer", "cheekpuff"}) {
    if (StartsWith(n, p)) return ShapeRole::kUpperFace;
  }
  return ShapeRole::kOther;
}

std::string MirrorShapeName(std::string_view name) {
  if (EndsWith(name, "Left")) return std::string(name.substr(0, name.size() - 4)) + "Right";
  if (EndsWith(name, "Right")) return std::string(name.substr(0, name.size() - 5)) + "Left";
  return {};
}

std::string_view SmileStageName(SmileStage stage) {
  switch (stage) {
    case SmileStage::kSmile:
      return "smile";
    case SmileStage::kMouth:
      return "mouth";
    case SmileStage::kAntagonists:
      return "antagonists";
    case SmileStage::kAll:
      return "all";
  }
  return "unknown";
}

namespace {

// The smile set of item 2 (with its fallbacks), as a mask over the rig's shapes.
std::vector<unsigned char> SmileSet(const Rig& rig) {
  std::vector<unsigned char> in(rig.blendshapes.size(), 0);
  bool any = false;
  for (std::size_t b = 0; b < in.size(); ++b) {
    in[b] = ClassifyShape(rig.blendshapes[b].name) == ShapeRole::kSmile ? 1 : 0;
    any = any || in[b];
  }
  if (any) return in;
  for (std::size_t b = 0; b < in.size(); ++b) {
    const Blendshape& s = rig.blendshapes[b];
    in[b] = ClassifyShape(s.name) == ShapeRole::kOther && MovesFeaturePoints(rig, s) ? 1 : 0;
    any = any || in[b];
  }
  if (!any) std::fill(in.begin(), in.end(), 1);
  return in;
}

// The stage that first adds shape b (given the smile-set mask).
int FirstStage(const Rig& rig, const std::vector<unsigned char>& smile_set, std::size_t b) {
  if (smile_set[b]) return 0;
  switch (ClassifyShape(rig.blendshapes[b].name)) {
    case ShapeRole::kSmile:
    case ShapeRole::kOther:
      return 1;
    case ShapeRole::kAntagonist:
      return 2;
    case ShapeRole::kUpperFace:
      return 3;
  }
  return 3;
}

}  // namespace

std::vector<std::string> SmileShapeNames(const Rig& rig, SmileStage stage) {
  const std::vector<unsigned char> smile_set = SmileSet(rig);
  std::vector<std::string> out;
  for (std::size_t b = 0; b < rig.blendshapes.size(); ++b) {
    if (FirstStage(rig, smile_set, b) <= static_cast<int>(stage)) {
      out.push_back(rig.blendshapes[b].name);
    }
  }
  return out;
}

SolverOptions SmileSolverOptions(const Rig& rig, const Eigen::Vector3d& feature_scale,
                                 SmileStage stage) {
  SolverOptions o;
  o.feature_scale = feature_scale;
  o.both_corners = true;
  o.regularization = 1e-3;  // > 0: run the rest phase (its size does not trade fit, solver.h)
  const std::vector<unsigned char> smile_set = SmileSet(rig);
  for (std::size_t b = 0; b < rig.blendshapes.size(); ++b) {
    const int first = FirstStage(rig, smile_set, b);
    if (first > static_cast<int>(stage)) continue;
    const std::string& name = rig.blendshapes[b].name;
    o.blendshapes.push_back(name);
    const double cost = (name == "mouthSmileLeft" || name == "mouthSmileRight")
                            ? kSmileRestCost
                            : kStageCost[static_cast<std::size_t>(first)];
    if (cost != 1.0) o.rest_costs.emplace_back(name, cost);
  }
  const bool soft = HasRightCorner(rig);
  o.coupling = soft ? kPairCoupling : 0.0;
  for (const std::string& name : o.blendshapes) {
    if (!EndsWith(name, "Left")) continue;
    const std::string mirror = MirrorShapeName(name);
    if (std::find(o.blendshapes.begin(), o.blendshapes.end(), mirror) == o.blendshapes.end()) {
      continue;
    }
    (soft ? o.coupled : o.symmetric).emplace_back(name, mirror);
  }
  return o;
}

Result<SmileSolver> SmileSolver::Create(const Rig& rig, const Eigen::Vector3d& feature_scale,
                                        int max_iterations) {
  SmileSolver out;
  for (int s = 0; s < kNumSmileStages; ++s) {
    const auto stage = static_cast<SmileStage>(s);
    SolverOptions o = SmileSolverOptions(rig, feature_scale, stage);
    // A stage that adds nothing the fit can see is left out.
    if (!out.stages_.empty() && !AddsVisibleShape(rig, out.stages_.back().shapes, o.blendshapes))
      continue;
    o.max_iterations = max_iterations;
    std::vector<std::string> shapes = o.blendshapes;
    Result<BlendshapeSolver> solver = BlendshapeSolver::Create(rig, o);
    if (!solver) return Unexpected(solver.error());
    out.stages_.push_back(Stage{stage, std::move(*solver), std::move(shapes)});
  }
  out.scratch_ = out.MakeSummary();
  out.last_ = out.MakeSummary();
  return out;
}

std::size_t SmileSolver::HeapBytes() const {
  using smiled::HeapBytes;
  std::size_t bytes = stages_.capacity() * sizeof(Stage);
  for (const Stage& s : stages_) bytes += s.solver.HeapBytes() + HeapBytes(s.shapes);
  for (const SolverSummary* s : {&scratch_, &last_}) bytes += HeapBytes(s->weights);
  return bytes;
}

bool SmileSolver::ReachProofDue(std::size_t s) {
  ProofRecord& r = proof_records_[s];
  if (proof_always_ || r.run < kProofTrial || r.proven * kProofBreakEven >= r.run) return true;
  if (++r.passed < kProofRecheck) return false;
  r.passed = 0;
  return true;
}

void SmileSolver::RecordReachProof(std::size_t s, bool proven) {
  ProofRecord& r = proof_records_[s];
  ++proofs_run_;
  ++r.run;
  r.proven += proven ? 1 : 0;
  if (r.run >= kProofWindow) {
    r.run /= 2;
    r.proven /= 2;
  }
}

std::size_t SmileSolver::Solve(const FeatureVector& target, const SideTargets& sides,
                               SolverSummary* summary) {
  // The narrower stages are screened (SolveEffort::kScreen): a stage's answer is used when it
  // reaches the target, and then it was solved in full. A stage that cannot reach it cost six
  // starts, the escape sweep and a rest phase before (a quarter of the demo model's smiles
  // on facecap need the second stage), of which only the starts decide "reached". A stage
  // the reach proof rules out is not screened at all: its screen could only fail.
  for (std::size_t s = 0; s < stages_.size(); ++s) {
    const bool last = s + 1 == stages_.size();
    if (!last && reach_proof_ && ReachProofDue(s)) {
      const bool proven = stages_[s].solver.ProvablyUnreachable(target, sides);
      RecordReachProof(s, proven);
      if (proven) {
        ++stages_skipped_;
        continue;
      }
    }
    stages_[s].solver.Solve(target, sides, summary,
                            last ? SolveEffort::kFull : SolveEffort::kScreen);
    if (summary->reachable) return s;
    if (summary->termination == SolverTermination::kInvalidTarget) return 0;
  }
  // No screen reached the target: the closest of the full solves, the first on ties (a
  // narrower stage's full solve may still reach it, through its escape sweep). The last
  // stage's full answer is at hand: keep it rather than solve it again.
  const std::size_t last = stages_.size() - 1;
  if (last == 0) return 0;
  std::swap(*summary, last_);
  stages_.front().solver.Solve(target, sides, summary);
  std::size_t chosen = 0;
  for (std::size_t s = 1; s < last && !summary->reachable; ++s) {
    stages_[s].solver.Solve(target, sides, &scratch_);
    if (scratch_.reachable || scratch_.residual < summary->residual) {
      std::swap(*summary, scratch_);
      chosen = s;
    }
  }
  if (!summary->reachable && last_.residual < summary->residual) {
    std::swap(*summary, last_);
    chosen = last;
  }
  return chosen;
}

}  // namespace smiled
