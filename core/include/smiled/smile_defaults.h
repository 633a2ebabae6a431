// smiled/smile_defaults.h — the solve options that make a rig smile look like a smile
// (issue 20; DESIGN §5 "Defaults that make it a smile").
//
// Measured before these defaults: every facial-space point was hit to 1e-11, yet default
// rig smiles on facecap were one-sided smirks and grimaces (the features read the left
// corner only; all shapes moved freely; nothing chose among the exact solutions). The
// defaults, used by the server when a request gives no `options`:
//
//  1. Both corners. The solve fits five residuals (solver.h): the left corner, the right
//     corner mirrored across the sagittal plane, and dental show, so a target sets both
//     corners. A rig without `mouth_corner_right` is fitted on the left corner alone.
//  2. The smile's own shapes (kSmileShapes, ARKit names as the loaders canonicalise them,
//     "mouthSmile_L" → "mouthSmileLeft"): smile, stretch, upper-up, lower-down, dimple (per
//     side), jawOpen and the cheek squints. Left out: the antagonists (frown, pucker,
//     funnel, press, roll, shrug) and everything above the mouth (brows, eyes, nose), see
//     ClassifyShape(). A rig with only some of them uses those; a rig with none of them
//     uses every shape that moves a control point the features read and is not an
//     antagonist or above the mouth by name; failing that, every shape.
//     Exact first (DESIGN §5) outranks the subset: a target the smile shapes cannot reach
//     is solved again on a wider set, in SmileStage order — the other mouth and jaw shapes
//     (mouthLeft/Right, jaw sideways/forward, mouthClose …), then the antagonists, then
//     every shape — until one reaches it (the closest of them otherwise). Each wider set
//     makes its additions expensive in the rest cost (kStageCost), so they are used as
//     little as the fit allows. The answer names the stage and its shapes.
//  3. ARKit Left/Right pairs tied, detected from names ("…Left" / "…Right"; the rig
//     formats have no explicit grouping, so names are the only source). With both corners
//     fitted the tie is soft (coupled, τ = kPairCoupling): the fit may move a pair apart
//     when the rig itself is asymmetric, which is what keeps the corners level. Without a
//     right corner the pairs are tied hard (SolverOptions::symmetric).
//  4. A natural choice among the exact solutions (DESIGN §5 "exact first" unchanged: the
//     rest phase only moves along the exact solutions). The rest pose is neutral (w0 = 0)
//     and the rest cost is the least weighted total activation
//         Q(w) = Σ_b c_b w_b² + τ Σ_pairs (w_left − w_right)²,
//     with c = kSmileRestCost for the smile shapes (cheap: the solution leans on them), 1
//     for the other smile-set shapes and kStageCost for the shapes a wider stage adds.
//     Antagonists are not co-activated with the smile: they are absent until the
//     antagonist stage, and costly there. The solve stays deterministic (fixed seed, fixed
//     starts, fixed stage order).
//
// Explicit options replace all of this (the server then behaves as before issue 20).
//
// Thread-safety: free functions on values; safe from any thread.
#ifndef SMILED_SMILE_DEFAULTS_H_
#define SMILED_SMILE_DEFAULTS_H_

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "smiled/rig.h"
#include "smiled/solver.h"

namespace smiled {

// The default shapes of a smile target, in this order (ARKit names).
inline constexpr std::array<std::string_view, 13> kSmileShapes = {"mouthSmileLeft",
                                                                  "mouthSmileRight",
                                                                  "mouthStretchLeft",
                                                                  "mouthStretchRight",
                                                                  "mouthUpperUpLeft",
                                                                  "mouthUpperUpRight",
                                                                  "mouthLowerDownLeft",
                                                                  "mouthLowerDownRight",
                                                                  "mouthDimpleLeft",
                                                                  "mouthDimpleRight",
                                                                  "jawOpen",
                                                                  "cheekSquintLeft",
                                                                  "cheekSquintRight"};

inline constexpr double kSmileRestCost = 0.25;  // c_b of mouthSmileLeft/Right
inline constexpr double kPairCoupling = 4.0;    // τ of the soft Left/Right tie

// What a shape is to a smile, by its (ARKit-style) name, case-insensitively.
enum class ShapeRole {
  kSmile,       // in kSmileShapes
  kAntagonist,  // mouthFrown*, mouthPucker, mouthFunnel, mouthPress*, mouthRoll*, mouthShrug*
  kUpperFace,   // brow*, eye*, noseSneer*, cheekPuff: above the mouth, or not a smile's
  kOther,       // anything else (jawLeft, mouthLeft, mouthClose, tongueOut, unknown names)
};
ShapeRole ClassifyShape(std::string_view name);

// The shape sets tried in order (item 2): each adds to the one before.
enum class SmileStage {
  kSmile = 0,        // the smile set (kSmileShapes, or the fallback of item 2)
  kMouth = 1,        // + the kOther shapes
  kAntagonists = 2,  // + the antagonists
  kAll = 3,          // + everything else (every shape of the rig)
};
inline constexpr int kNumSmileStages = 4;
// "smile", "mouth", "antagonists", "all".
std::string_view SmileStageName(SmileStage stage);
// The rest cost c_b of a shape first added by `stage` (the smile shapes themselves:
// kSmileRestCost).
inline constexpr std::array<double, kNumSmileStages> kStageCost = {1.0, 4.0, 25.0, 100.0};

// The other side's name of an ARKit Left/Right shape ("mouthSmileLeft" ↔
// "mouthSmileRight"); empty when the name ends in neither.
std::string MirrorShapeName(std::string_view name);

// The shapes a stage moves on `rig`, in rig order.
std::vector<std::string> SmileShapeNames(const Rig& rig, SmileStage stage = SmileStage::kSmile);

// The options of one stage for `rig` (items 1–4 above) on the given feature scale; the
// other fields keep SolverOptions' defaults (the caller may set max_iterations).
SolverOptions SmileSolverOptions(const Rig& rig,
                                 const Eigen::Vector3d& feature_scale = kDefaultFeatureScale,
                                 SmileStage stage = SmileStage::kSmile);

// The default smile solve: one BlendshapeSolver per stage that adds a shape the fit can see
// (one that moves a feature point, alone or in a corrective), tried in order until
// one reaches the target. Like BlendshapeSolver: one per thread; Solve() does not allocate
// when the summary comes from MakeSummary().
class SmileSolver {
 public:
  // The errors of BlendshapeSolver::Create (a rig that fails ValidateRig, no shapes).
  // `max_iterations` as SolverOptions::max_iterations.
  static Result<SmileSolver> Create(const Rig& rig,
                                    const Eigen::Vector3d& feature_scale = kDefaultFeatureScale,
                                    int max_iterations = SolverOptions{}.max_iterations);

  SolverSummary MakeSummary() const { return stages_.front().solver.MakeSummary(); }

  // Solves on the stages in order; returns the index (into stages()) of the stage whose
  // answer is in `summary`: the first that reached the target, else the closest.
  std::size_t Solve(const FeatureVector& target, const SideTargets& sides, SolverSummary* summary);
  std::size_t Solve(const FeatureVector& target, SolverSummary* summary) {
    return Solve(target, SideTargets{}, summary);
  }

  struct Stage {
    SmileStage stage;
    BlendshapeSolver solver;
    std::vector<std::string> shapes;  // the shapes this stage moves, in rig order
  };
  const std::vector<Stage>& stages() const { return stages_; }

  // The reach proof (BlendshapeSolver::ProvablyUnreachable): a narrower stage whose box
  // provably cannot reach the target is skipped instead of screened. The answer is the same
  // either way (the screen would rule the stage out); only the work differs. On by default;
  // off to compare. stages_skipped() counts the stages skipped so far.
  //
  // The proof pays where it fires: on facecap a proof costs 3.3-4.5 us and a screen it
  // spares about 113 us (High's targets, smile stage), so a stage whose proofs fire less
  // than once in kProofBreakEven runs loses by them. Such a stage the solver proves only
  // every kProofRecheck-th time (ReachProofDue). On the demo model's High smiles the mouth
  // stage's proof never fired and took about 6 % of the rig call's time under perf (3.6 of
  // the 9.2 us of proofs per target). Each stage keeps its own record (the first
  // kProofTrial proofs always run; the record halves every kProofWindow proofs, so it follows
  // a change of targets). The answers stay the same, as with the proof off.
  static constexpr std::uint32_t kProofBreakEven = 32;
  static constexpr std::uint32_t kProofRecheck = 16;
  static constexpr std::uint32_t kProofTrial = 32;
  static constexpr std::uint32_t kProofWindow = 1024;
  void set_reach_proof(bool on) { reach_proof_ = on; }
  // Prove at every call (the record is kept but not used): to compare.
  void set_reach_proof_always(bool always) { proof_always_ = always; }
  std::size_t stages_skipped() const { return stages_skipped_; }
  std::size_t proofs_run() const { return proofs_run_; }

  // Bytes this solver holds on the heap: its stages' solvers and shape names, and its
  // summaries (smiled/heap_bytes.h; sizeof(SmileSolver) not included).
  std::size_t HeapBytes() const;

 private:
  SmileSolver() = default;
  std::vector<Stage> stages_;
  SolverSummary scratch_;
  SolverSummary last_;  // the last stage's full answer while the others are compared
  // Whether stage s's proof runs this time (the record above), counting the call.
  bool ReachProofDue(std::size_t s);
  // Stage s's proof fired or not this time.
  void RecordReachProof(std::size_t s, bool proven);

  bool reach_proof_ = true;
  bool proof_always_ = false;
  std::size_t stages_skipped_ = 0;
  std::size_t proofs_run_ = 0;
  struct ProofRecord {
    std::uint32_t run = 0, proven = 0;
    std::uint32_t passed = 0;  // calls since the last proof, while it does not pay
  };
  std::array<ProofRecord, kNumSmileStages> proof_records_{};
};

}  // namespace smiled

#endif  // SMILED_SMILE_DEFAULTS_H_
