// Tests of smiled/animation.h: the Beta(2, 4) profile against its closed form and finite
// differences, and the clips: neutral at both ends, exactly the apex during the hold, every
// frame within [0, apex], the velocity peak early in the onset, and the delayed side.
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <catch2/catch.hpp>

#include "smiled/animation.h"
#include "smiled/random.h"

namespace smiled {
namespace {

// The Beta(2, 4) CDF as a Bernstein sum (the oracle of the Horner form).
double BetaCdf24(double u) {
  const double c[6] = {1, 5, 10, 10, 5, 1};
  double s = 0.0;
  for (int j = 2; j <= 5; ++j) s += c[j] * std::pow(u, j) * std::pow(1.0 - u, 5 - j);
  return s;
}

TEST_CASE("animation: the profile is the Beta(2, 4) CDF, smooth, velocity peak at 1/4",
          "[animation]") {
  CHECK(SmileOnsetProfile(0.0) == 0.0);
  CHECK(SmileOnsetProfile(1.0) == Approx(1.0).margin(1e-15));
  CHECK(SmileOnsetProfile(-1.0) == 0.0);
  CHECK(SmileOnsetProfile(2.0) == Approx(1.0).margin(1e-15));
  double best_u = 0.0, best_v = -1.0, previous = 0.0;
  for (int i = 1; i < 1000; ++i) {
    const double u = i / 1000.0;
    CHECK(SmileOnsetProfile(u) == Approx(BetaCdf24(u)).margin(1e-14));
    CHECK(SmileOnsetProfile(u) >= previous);  // monotone
    previous = SmileOnsetProfile(u);
    const double h = 1e-6;
    const double fd = (SmileOnsetProfile(u + h) - SmileOnsetProfile(u - h)) / (2 * h);
    CHECK(SmileOnsetVelocity(u) == Approx(fd).margin(1e-6));
    if (SmileOnsetVelocity(u) > best_v) {
      best_v = SmileOnsetVelocity(u);
      best_u = u;
    }
  }
  CHECK(best_u == Approx(0.25).margin(1e-3));
  // Smooth at the keyframes: zero velocity where the onset starts and ends.
  CHECK(SmileOnsetVelocity(0.0) == 0.0);
  CHECK(SmileOnsetVelocity(1e-6) < 1e-4);
  CHECK(SmileOnsetVelocity(1.0 - 1e-3) < 1e-6);
}

TEST_CASE("animation: sides from ARKit names", "[animation]") {
  CHECK(ShapeSide("mouthSmileLeft") == FaceSide::kLeft);
  CHECK(ShapeSide("mouthSmileRight") == FaceSide::kRight);
  CHECK(ShapeSide("jawOpen") == FaceSide::kNone);
  CHECK(FaceSideName(FaceSide::kRight) == "right");
}

const std::vector<std::string> kShapes = {"mouthSmileLeft", "mouthSmileRight", "jawOpen"};
const std::vector<double> kApex = {0.81, 0.77, 0.12};

TEST_CASE("animation: clips start and end neutral, hold the apex, stay within [0, apex]",
          "[animation]") {
  for (const ClipDelay delay :
       {ClipDelay{}, ClipDelay{FaceSide::kRight, 0.0625}, ClipDelay{FaceSide::kLeft, 0.1249}}) {
    for (const double fps : {24.0, 30.0, 60.0, 7.0}) {
      ClipTiming timing;
      timing.fps = fps;
      auto clip = MakeClip(kShapes, kApex, timing, delay);
      REQUIRE(clip);
      const std::size_t n = clip->times.size();
      REQUIRE(n == ClipFrameCount(timing, delay.seconds));
      CHECK(clip->times.front() == 0.0);
      CHECK(clip->times.back() >=
            delay.seconds + timing.onset_s + timing.hold_s + timing.offset_s - 1e-12);
      CHECK(clip->times[n - 2] < delay.seconds + timing.onset_s + timing.hold_s + timing.offset_s);
      bool all_at_apex = false;
      for (std::size_t k = 0; k < n; ++k) {
        bool at_apex = true;
        for (std::size_t s = 0; s < kShapes.size(); ++s) {
          const double w = clip->curves[s][k];
          CHECK(w >= 0.0);
          CHECK(w <= kApex[s]);
          at_apex = at_apex && w == kApex[s];
        }
        all_at_apex = all_at_apex || at_apex;
      }
      CHECK(all_at_apex);
      for (std::size_t s = 0; s < kShapes.size(); ++s) {
        CHECK(clip->curves[s].front() == 0.0);
        CHECK(clip->curves[s].back() == 0.0);
      }
    }
  }
}

// The time of the largest frame-to-frame rise of a curve (the sampled velocity peak).
double PeakRiseTime(const std::vector<double>& curve, const std::vector<double>& times) {
  std::size_t best = 0;
  for (std::size_t k = 1; k + 1 < curve.size(); ++k) {
    if (curve[k + 1] - curve[k] > curve[best + 1] - curve[best]) best = k;
  }
  return 0.5 * (times[best] + times[best + 1]);
}

TEST_CASE("animation: the velocity peak lies in the first half of the onset", "[animation]") {
  for (const double onset : {0.25, 0.4, 0.6}) {
    ClipTiming timing;
    timing.fps = 120;
    timing.onset_s = onset;
    const ClipDelay delay{FaceSide::kLeft, 0.05};
    auto clip = MakeClip(kShapes, kApex, timing, delay);
    REQUIRE(clip);
    const double left = PeakRiseTime(clip->curves[0], clip->times) - delay.seconds;
    const double right = PeakRiseTime(clip->curves[1], clip->times);
    const double jaw = PeakRiseTime(clip->curves[2], clip->times);
    for (double t : {left, right, jaw}) {
      CHECK(t > 0.0);
      CHECK(t < onset / 2);
    }
  }
}

TEST_CASE("animation: the delayed side starts later by the delay, the other at 0", "[animation]") {
  ClipTiming timing;
  timing.fps = 200;  // 5 ms frames
  const ClipDelay delay{FaceSide::kRight, 0.1};
  auto clip = MakeClip(kShapes, kApex, timing, delay);
  REQUIRE(clip);
  auto first_moving = [&](std::size_t s) {
    for (std::size_t k = 0; k < clip->times.size(); ++k) {
      if (clip->curves[s][k] > 0.0) return clip->times[k];
    }
    return -1.0;
  };
  auto last_moving = [&](std::size_t s) {
    for (std::size_t k = clip->times.size(); k-- > 0;) {
      if (clip->curves[s][k] > 0.0) return clip->times[k];
    }
    return -1.0;
  };
  CHECK(first_moving(0) == Approx(0.005));
  CHECK(first_moving(2) == Approx(0.005));               // no side: the leading timing
  CHECK(first_moving(1) == Approx(0.105).margin(1e-9));  // right: 100 ms later
  CHECK(last_moving(1) - last_moving(0) == Approx(0.1).margin(1e-9));
  // Right at t is left's profile at t − delay (apex ratio aside).
  for (std::size_t k = 20; k < clip->times.size(); ++k) {
    CHECK(clip->curves[1][k] / kApex[1] == Approx(clip->curves[0][k - 20] / kApex[0]).margin(1e-9));
  }
}

TEST_CASE("animation: delays are in [0, max) on a random side; 0 is mirrored", "[animation]") {
  Rng rng = MakeRng(5);
  int left = 0, right = 0;
  for (int i = 0; i < 2000; ++i) {
    const ClipDelay d = SampleClipDelay(0.125, rng);
    CHECK(d.seconds >= 0.0);
    CHECK(d.seconds < 0.125);
    (d.side == FaceSide::kLeft ? left : right) += 1;
    CHECK(d.side != FaceSide::kNone);
  }
  CHECK(left > 900);
  CHECK(right > 900);
  const ClipDelay none = SampleClipDelay(0.0, rng);
  CHECK(none.side == FaceSide::kNone);
  CHECK(none.seconds == 0.0);
}

TEST_CASE("animation: bad timings are refused naming the field", "[animation]") {
  ClipTiming t;
  t.fps = 0;
  CHECK(t.Validate().field() == "fps");
  t = {};
  t.onset_s = 0;
  CHECK(t.Validate().field() == "onset_ms");
  t = {};
  t.hold_s = -0.1;
  CHECK(t.Validate().field() == "hold_ms");
  t = {};
  t.offset_s = std::nan("");
  CHECK(t.Validate().field() == "offset_ms");
  const std::vector<double> short_apex = {0.1};
  CHECK(!MakeClip(kShapes, short_apex, ClipTiming{}, {}));
  CHECK(!MakeClip(kShapes, kApex, ClipTiming{}, ClipDelay{FaceSide::kLeft, -1.0}));
}

}  // namespace
}  // namespace smiled
