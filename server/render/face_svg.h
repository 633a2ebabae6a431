// server/render/face_svg.h — a drawn frontal face for a facial-space point (DESIGN §2).
//
// RenderFaceSvg draws a clean cartoon face whose mouth is built from the point itself, in
// the frontal plane as a viewer sees it (SVG y grows downwards, so the face's up axis is
// −y and its left, the character's own left, is +x):
//   - pupils P_l, P_r at ±IPD/2 of the face's centre line, so IPD is the drawing's unit;
//   - the mouth opening's upper and lower midpoints U, L on the centre line with
//     |U − L| = dental_show · IPD (the upper lip stays put; the jaw drops);
//   - M = (U + L)/2 and the corners C_l = M + e·IPD·(cos a, sin a) in the face frame,
//     C_r its mirror image (the face is symmetric), e = lip_corner_extension, a = angle;
//   - the opening is filled dark with teeth (upper row, and a lower row when wide open)
//     clipped to it, iff dental_show > 0.
// The geometry is machine-readable, so tests and tools can recompute the features from
// the SVG: circles `#pupil-left`/`#pupil-right` (cx, cy), and the path `#mouth-opening`
// "M C_r Q q_u C_l Q q_l C_r Z" whose two quadratic Béziers pass through U and L at
// t = 1/2. The `#mouth` group also carries data-* attributes with the same points.
//
// Deterministic: the same input and options give byte-identical output (fixed-precision
// number formatting, no clocks, no random ids). Pure and thread-safe.
#ifndef SMILED_SERVER_RENDER_FACE_SVG_H_
#define SMILED_SERVER_RENDER_FACE_SVG_H_

#include <cstddef>
#include <string>

#include "smiled/status.h"

namespace smiled::server {

// A facial-space point (DESIGN §2): degrees, and fractions of the inter-pupillary distance.
struct FaceSvgInput {
  double lip_corner_angle = 0.0;       // degrees; positive: corners above the mouth centre
  double lip_corner_extension = 0.40;  // |C − M| / IPD
  double dental_show = 0.0;            // |U − L| / IPD
};

// Accepted input ranges. Wider than any plausible face so that exploratory points still
// draw; the drawing keeps its frame, so extreme mouths may leave the head outline.
struct FaceSvgLimits {
  static constexpr double kMaxAbsAngle = 60.0;   // lip_corner_angle in [−60, 60]
  static constexpr double kMaxExtension = 1.5;   // lip_corner_extension in (0, 1.5]
  static constexpr double kMaxDentalShow = 1.0;  // dental_show in [0, 1]
  static constexpr int kMinSizePx = 16;          // FaceSvgOptions::size_px
  static constexpr int kMaxSizePx = 4096;
  static constexpr std::size_t kMaxTextBytes = 200;  // title and label
};

struct FaceSvgOptions {
  // Rendered width in CSS pixels; the height is width · 5/4 (the viewBox is 200 × 250).
  int size_px = 240;
  // Accessible title (<title>, XML-escaped); empty = a title describing the point.
  std::string title;
  // Optional caption drawn under the chin (XML-escaped); empty = none.
  std::string label;
  // Background fill: "" or "none" = transparent, else "#rgb", "#rrggbb" or a CSS colour
  // keyword (letters only).
  std::string background;
};

// OK, or InvalidArgument naming the offending field ("lip_corner_angle", ...): every value
// must be finite and inside FaceSvgLimits. Unchanged: everything.
Status ValidateFaceSvgInput(const FaceSvgInput& point);

// OK, or InvalidArgument naming "size", "title", "label" or "background" (a size outside
// FaceSvgLimits, text longer than kMaxTextBytes or not valid UTF-8, a colour that is not
// of the forms above).
Status ValidateFaceSvgOptions(const FaceSvgOptions& options);

// The SVG document (UTF-8, with XML declaration) for `point`. Callers validate first; an
// input that fails validation is still drawn, clamped into the limits (NaN → the default
// value), so the result is always well-formed SVG.
std::string RenderFaceSvg(const FaceSvgInput& point, const FaceSvgOptions& options = {});

// Escapes &, <, >, " and ' for XML text and attribute values. Control characters other
// than tab/newline are dropped (they are not allowed in XML 1.0) and bytes that are not
// valid UTF-8 become U+FFFD, so the result is always legal XML character data.
std::string XmlEscape(const std::string& text);

}  // namespace smiled::server

#endif  // SMILED_SERVER_RENDER_FACE_SVG_H_
