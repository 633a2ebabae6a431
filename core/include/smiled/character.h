// smiled/character.h — a character's own way of smiling (DESIGN §13): a stable base smile
// per (character id, level) and per-call smiles drawn around it within a style radius.
//
// The base. A character's *anchor* is a point of the sampling domain (scaled space) that
// depends on nothing but the id and the level label: CharacterHash (64-bit FNV-1a over the
// bytes, finalised with SplitMix64's mixer; never std::hash, which may differ between
// builds) seeds MakeRng, whose first draws give a uniform point of the domain box. For one
// model version the base is
//   * the anchor itself when the version's region contains it, else
//   * the nearest point of the region to the anchor that CharacterBaseFrom finds (below).
// This is how "a new model version that no longer contains the base smile uses the nearest
// point of the new region" is read: the anchor is version-independent, so every version
// whose region still contains it keeps exactly the same base (what a game wants: a
// character's smile does not jump when the survey retrains the model), and one that has
// lost it moves the base to the region's edge nearest to it — the smallest change. A base
// is therefore a deterministic function of (id, level, model version) — the region of the
// version — as DESIGN §13 asks, and restarts give the same base because the region is
// rebuilt bit for bit from the persisted version.
// The price of that reading: an anchor outside the region lands on the region's edge, so
// when the region is a small part of the domain most characters sit near its boundary
// (their jitter then fills the part of the style ball inside the region). A uniform draw of
// the region per version would spread the bases evenly, but would move every character at
// every retrain, and the "nearest point" rule would never apply.
//
// The nearest point. The region has no closed form (a PVL vote, possibly intersected with a
// confidence level set), so CharacterBaseFrom searches it: `pool` is an exact-uniform draw of
// the region (the model's sampler, fixed seed); the segments from the kBaseCandidates pool
// points nearest the anchor (inside) to the anchor (outside) are bisected down to
// kBisectionTolerance, and the crossing nearest the anchor is refined locally (rounds of
// starts drawn in a shrinking ball around it, each bisected towards the anchor). The result
// is always a point the region test accepts, at most as far from the anchor as the nearest
// pool point; it approximates the nearest point of the region (a local search: a region
// with a nearer part that no pool point near the anchor leads to is missed). Measured
// (tests): within 1e-4 of the exact distance to a ball region; on the demo model, the
// distance found for the PVL region was at most 2.2 % above that found for the calibrated
// region inside it (which bounds the exact one).
//
// The jitter. SampleAroundBase draws points exactly uniform over
//   ball(base, radius) ∩ domain box ∩ region   (Euclidean, scaled space)
// by rejection: a uniform point of the ball (a uniform point of the cube [-1, 1]^d kept when
// inside the unit ball, then scaled), accepted iff it lies in the box and the region test
// accepts it. Its proposals are capped; when the cap is reached (the ball ∩ region is a tiny
// part of the ball), the missing points are the base itself and the result says so
// (fell_back, message): never an endless loop, never a point outside the ball or region.
//
// Thread-safety: free functions on values; a RegionTest must be safe to call from the
// calling thread. Determinism: everything is a function of its arguments and the Rng.
#ifndef SMILED_CHARACTER_H_
#define SMILED_CHARACTER_H_

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>

#include <Eigen/Core>

#include "smiled/random.h"
#include "smiled/status.h"

namespace smiled {

// Character ids are 1 to this many bytes.
inline constexpr std::size_t kMaxCharacterIdBytes = 128;
// style_radius: the default and the largest accepted value (scaled space, where the domain
// is about the unit cube: 0.5 is half its side).
inline constexpr double kDefaultStyleRadius = 0.05;
inline constexpr double kMaxStyleRadius = 0.5;
// The exact-uniform pool callers draw for the nearest-point search, and its seed.
inline constexpr std::size_t kCharacterPoolSize = 4096;
inline constexpr std::uint64_t kCharacterPoolSeed = 0x636861726163746bULL;  // "charactk"
// Pool points whose segments to the anchor are bisected.
inline constexpr std::size_t kBaseCandidates = 32;
// Bisection stops when the bracket is shorter than this (scaled units).
inline constexpr double kBisectionTolerance = 1e-9;

// Membership of a scaled point (dim doubles) in the region.
using RegionTest = std::function<bool(const double* scaled)>;

// 64-bit FNV-1a over a length-prefixed encoding of (id, level), then SplitMix64's finaliser
// (so that ids differing in one byte differ in about half of the bits). Stable across
// builds, platforms and releases.
std::uint64_t CharacterHash(std::string_view id, std::string_view level);

// The anchor of `hash` in the box [lower, upper] (scaled space, same sizes, lower <= upper):
// lower + (upper - lower) ∘ u, u the first dim draws of Uniform01(MakeRng(hash, stream 0)).
Eigen::VectorXd CharacterAnchor(std::uint64_t hash, const Eigen::VectorXd& lower,
                                const Eigen::VectorXd& upper);

struct CharacterBase {
  Eigen::VectorXd anchor;  // scaled
  Eigen::VectorXd point;   // the base, scaled; inside the region
  bool projected = false;  // the region did not contain the anchor: point is the nearest found
  double distance = 0.0;   // |point - anchor| (0 when not projected)
};

// The base of an anchor (see the header comment). `pool`: rows = points of the region in
// scaled space (an exact-uniform draw; rows the test rejects are skipped). Errors:
// InvalidArgument when sizes disagree or values are not finite (field "pool"), and
// FailedPrecondition when the anchor is outside and no pool row is accepted by the test.
Result<CharacterBase> CharacterBaseFrom(const Eigen::VectorXd& anchor, const Eigen::MatrixXd& pool,
                                        const RegionTest& inside);

struct JitterOptions {
  double radius = kDefaultStyleRadius;  // (0, kMaxStyleRadius]
  std::size_t count = 1;                // points wanted, [1, 1e6]
  // Proposals before falling back; 0 = auto: 2000 + 200 × count (an acceptance of 0.5 %).
  std::size_t max_attempts = 0;
  // InvalidArgument naming "radius" or "count".
  Status Validate() const;
};

struct JitterResult {
  Eigen::MatrixXd points;  // rows = count points, scaled space, in draw order
  std::size_t proposals = 0;
  std::size_t accepted = 0;      // drawn rows; the rest (fell_back) are the base
  double acceptance_rate = 0.0;  // accepted / proposals (0 with no proposal)
  bool fell_back = false;
  std::string message;  // why, when fell_back
};

// Points uniform over ball(base, radius) ∩ [lower, upper] ∩ region (see the header comment),
// from `rng`. `base` must be in the box and accepted by `inside` (then the fallback is in
// the region too). Errors: JitterOptions::Validate; InvalidArgument ("base") for sizes that
// disagree or a base outside the box.
Result<JitterResult> SampleAroundBase(const Eigen::VectorXd& base, const Eigen::VectorXd& lower,
                                      const Eigen::VectorXd& upper, const RegionTest& inside,
                                      const JitterOptions& options, Rng& rng);

}  // namespace smiled

#endif  // SMILED_CHARACTER_H_
