// smiled/animation.h — a smile played over time (DESIGN §13): neutral → apex → hold →
// release, as one clip = frame times + one weight curve per blendshape (the glTF 2.0
// animation model: a sampler's input times and output values), so a JSON and a GLB writer
// serialise the same data.
//
// ## The time profile
//
// Trutoiu et al. (ACM TAP 2014) found that smiles whose timing is linearised look less
// genuine than the recorded ones, whose onset rises fast and then settles. The profile here
// is smooth (zero velocity where each phase starts and ends, so there is no jolt at the
// keyframes) and its velocity peaks early in the phase: the regularised incomplete beta
// function I_u(2, 4), the CDF of Beta(2, 4),
//
//     P(u) = Σ_{j=2..5} C(5, j) u^j (1 − u)^(5−j)          u ∈ [0, 1]
//          = 10u² − 20u³ + 15u⁴ − 4u⁵,
//     P'(u) = 20 u (1 − u)³,
//
// with P(0) = 0, P(1) = 1, P'(0) = P'(1) = 0, and the velocity peak at u = 1/4 (the mode of
// Beta(2, 4)): a quarter of the way into the onset, 45 % of the way to the apex by
// u = 0.3. The release uses the same curve, 1 − P(u) over the offset: the face lets go
// fast and settles slowly into neutral.
//
// A shape's weight at time t, with apex weight a and the start delay d of its side:
//     s = t − d;   w(t) = a · P(s / onset)                 for 0 ≤ s < onset
//                  w(t) = a                                for onset ≤ s ≤ onset + hold
//                  w(t) = a · (1 − P((s − onset − hold) / offset))   during the release
//                  w(t) = 0 before the start and after the release.
// So every frame lies between 0 and a (within the rig's [0, 1] box when a does), the hold
// frames are exactly a, and the first and last frames are neutral (w = 0).
//
// ## Left/right timing asymmetry
//
// Helwig et al. (PLOS ONE 2017): a slight delay of one side is rated better than a perfect
// mirror; delays over 125 ms are rated worse. One side (`delayed_side`) starts and ends
// `delay` seconds later than the other. A shape's side comes from its ARKit name
// (…Left / …Right, as MirrorShapeName() of smile_defaults.h pairs them); shapes of neither
// side (jawOpen) follow the leading side. The clip lasts delay + onset + hold + offset and
// is sampled at fps from t = 0 until a frame at or after that end (so the last is neutral).
//
// Thread-safety: free functions on values; safe from any thread.
#ifndef SMILED_ANIMATION_H_
#define SMILED_ANIMATION_H_

#include <cstddef>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "smiled/random.h"
#include "smiled/status.h"

namespace smiled {

// The profile P(u) above; u is clamped to [0, 1].
double SmileOnsetProfile(double u);
// Its derivative P'(u) = 20 u (1 − u)³ (0 outside [0, 1]).
double SmileOnsetVelocity(double u);

enum class FaceSide { kNone, kLeft, kRight };
// "none", "left", "right".
std::string_view FaceSideName(FaceSide side);
// kLeft for an ARKit "…Left" name, kRight for "…Right", else kNone.
FaceSide ShapeSide(std::string_view name);

struct ClipTiming {
  double fps = 30.0;      // frames per second, [1, 240]
  double onset_s = 0.4;   // neutral → apex, > 0
  double hold_s = 0.5;    // at the apex, ≥ 0
  double offset_s = 0.6;  // apex → neutral, > 0
  // InvalidArgument naming "fps", "onset_ms", "hold_ms" or "offset_ms" for a non-finite or
  // out-of-range value.
  Status Validate() const;
};

// The delayed side and its delay.
struct ClipDelay {
  FaceSide side = FaceSide::kNone;  // kNone: mirrored timing (delay 0)
  double seconds = 0.0;             // in [0, max)
};

// A delay for a bound of `max_s` seconds: side left or right with equal chance, delay
// uniform on [0, max_s); max_s = 0 gives {kNone, 0} and draws nothing. Two draws from `rng`.
ClipDelay SampleClipDelay(double max_s, Rng& rng);

// Frames of a clip of this timing and delay (the times of MakeClip()).
std::size_t ClipFrameCount(const ClipTiming& timing, double delay_s);

struct Clip {
  std::vector<double> times;                // seconds, from 0, step 1 / fps
  std::vector<std::string> shapes;          // the names given to MakeClip, in that order
  std::vector<std::vector<double>> curves;  // curves[s][k]: weight of shapes[s] at times[k]
};

// The clip of one smile: `shapes[i]` goes to `apex[i]` on the timing above. Errors:
// InvalidArgument for a bad timing (as Validate), shapes and apex of different sizes, a
// negative or non-finite delay, or a non-finite apex weight (field "apex").
Result<Clip> MakeClip(std::span<const std::string> shapes, std::span<const double> apex,
                      const ClipTiming& timing, const ClipDelay& delay);

}  // namespace smiled

#endif  // SMILED_ANIMATION_H_
