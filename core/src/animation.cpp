// A smile over time (smiled/animation.h): the Beta(2, 4) CDF profile, per-side delays and
// the sampled clip.
#include "smiled/animation.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "smiled/smile_defaults.h"

namespace smiled {

double SmileOnsetProfile(double u) {
  u = std::clamp(u, 0.0, 1.0);
  // 10u² − 20u³ + 15u⁴ − 4u⁵ in Horner form.
  return u * u * (10.0 + u * (-20.0 + u * (15.0 - 4.0 * u)));
}

double SmileOnsetVelocity(double u) {
  if (u <= 0.0 || u >= 1.0) return 0.0;
  const double v = 1.0 - u;
  return 20.0 * u * v * v * v;
}

std::string_view FaceSideName(FaceSide side) {
  switch (side) {
    case FaceSide::kLeft:
      return "left";
    case FaceSide::kRight:
      return "right";
    case FaceSide::kNone:
      break;
  }
  return "none";
}

FaceSide ShapeSide(std::string_view name) {
  // The same Left/Right pairing as the default solve's tied pairs.
  if (MirrorShapeName(name).empty()) return FaceSide::kNone;
  return name.ends_with("Left") ? FaceSide::kLeft : FaceSide::kRight;
}

namespace {

constexpr double kMinFps = 1.0;  // below, a clip of a few seconds has almost no frames
constexpr double kMaxFps = 240.0;
constexpr double kMaxPhaseS = 10.0;

Status CheckPhase(double v, bool zero_ok, const char* field) {
  const bool ok = std::isfinite(v) && (zero_ok ? v >= 0.0 : v > 0.0) && v <= kMaxPhaseS;
  if (ok) return Status::Ok();
  return Status::InvalidArgument(
      std::string("must be ") + (zero_ok ? "in [0, " : "in (0, ") + "10000] ms", field);
}

// The weight fraction of a shape whose side starts `start` seconds in, at time t.
double Fraction(double t, double start, const ClipTiming& timing) {
  const double s = t - start;
  if (s <= 0.0) return 0.0;
  if (s < timing.onset_s) return SmileOnsetProfile(s / timing.onset_s);
  const double release = s - timing.onset_s - timing.hold_s;
  if (release <= 0.0) return 1.0;
  if (release >= timing.offset_s) return 0.0;
  return 1.0 - SmileOnsetProfile(release / timing.offset_s);
}

}  // namespace

Status ClipTiming::Validate() const {
  if (!(std::isfinite(fps) && fps >= kMinFps && fps <= kMaxFps)) {
    return Status::InvalidArgument("must be in [1, 240]", "fps");
  }
  if (Status s = CheckPhase(onset_s, false, "onset_ms"); !s.ok()) return s;
  if (Status s = CheckPhase(hold_s, true, "hold_ms"); !s.ok()) return s;
  return CheckPhase(offset_s, false, "offset_ms");
}

ClipDelay SampleClipDelay(double max_s, Rng& rng) {
  if (!(max_s > 0.0)) return {};
  ClipDelay d;
  d.side = (rng() >> 63) != 0 ? FaceSide::kRight : FaceSide::kLeft;
  d.seconds = UniformReal(rng, 0.0, max_s);
  return d;
}

std::size_t ClipFrameCount(const ClipTiming& timing, double delay_s) {
  const double end = delay_s + timing.onset_s + timing.hold_s + timing.offset_s;
  return static_cast<std::size_t>(std::ceil(end * timing.fps - 1e-9)) + 1;
}

Result<Clip> MakeClip(std::span<const std::string> shapes, std::span<const double> apex,
                      const ClipTiming& timing, const ClipDelay& delay) {
  if (Status s = timing.Validate(); !s.ok()) return tl::unexpected(s);
  if (shapes.size() != apex.size()) {
    return tl::unexpected(Status::InvalidArgument("one apex weight per shape", "apex"));
  }
  if (!(std::isfinite(delay.seconds) && delay.seconds >= 0.0)) {
    return tl::unexpected(Status::InvalidArgument("must be finite and >= 0", "delay"));
  }
  for (double a : apex) {
    if (!std::isfinite(a)) {
      return tl::unexpected(Status::InvalidArgument("apex weights must be finite", "apex"));
    }
  }
  Clip clip;
  const std::size_t frames = ClipFrameCount(timing, delay.seconds);
  clip.times.resize(frames);
  for (std::size_t k = 0; k < frames; ++k) {
    clip.times[k] = static_cast<double>(k) / timing.fps;
  }
  clip.shapes.assign(shapes.begin(), shapes.end());
  clip.curves.resize(shapes.size());
  for (std::size_t i = 0; i < shapes.size(); ++i) {
    const FaceSide side = ShapeSide(shapes[i]);
    const double start = side != FaceSide::kNone && side == delay.side ? delay.seconds : 0.0;
    std::vector<double>& curve = clip.curves[i];
    curve.resize(frames);
    for (std::size_t k = 0; k < frames; ++k) {
      curve[k] = apex[i] * Fraction(clip.times[k], start, timing);
    }
  }
  return clip;
}

}  // namespace smiled
