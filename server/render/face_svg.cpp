#include "server/render/face_svg.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <numbers>
#include <string_view>

#include "server/http/utf8_text.h"

namespace smiled::server {
namespace {

// Layout of the 200 × 250 viewBox. The inter-pupillary distance is the drawing's unit, as
// it is the unit of facial space (DESIGN §2).
constexpr double kViewW = 200.0;
constexpr double kViewH = 250.0;
constexpr double kCx = 100.0;         // the face's centre line
constexpr double kIpd = 60.0;         // |P_l − P_r|
constexpr double kEyeY = 108.0;       // pupils
constexpr double kUpperLipY = 172.0;  // U: the upper inner-lip midpoint (fixed; the jaw drops)
constexpr double kChinMinY = 228.0;   // chin of a closed mouth
constexpr double kChinMaxY = 247.0;   // the frame
constexpr int kLipSamples = 40;       // polyline resolution of the outer lip contours

// Colours (presentation attributes only: no CSS, no scripts).
constexpr const char* kSkin = "#f3cba5";
constexpr const char* kSkinLine = "#b9825a";
constexpr const char* kHair = "#4b3526";
constexpr const char* kLip = "#c9605e";
constexpr const char* kLipLine = "#8e3b3b";
constexpr const char* kMouthInside = "#4a1c22";
constexpr const char* kTooth = "#fbfaf4";
constexpr const char* kToothLine = "#d6d2c4";
constexpr const char* kTongue = "#c0575f";
constexpr const char* kIris = "#5a7a3a";

struct Pt {
  double x = 0.0;
  double y = 0.0;
};

// A number with at most 4 decimals, no trailing zeros, never "-0": deterministic and
// locale-independent (snprintf runs in the "C" locale unless the program changes it).
std::string Num(double v) {
  if (!std::isfinite(v)) v = 0.0;
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.4f", v);
  std::string s(buf);
  if (s.find('.') != std::string::npos) {
    while (!s.empty() && s.back() == '0') s.pop_back();
    if (!s.empty() && s.back() == '.') s.pop_back();
  }
  if (s == "-0") s = "0";
  return s;
}

std::string P(Pt p) { return Num(p.x) + " " + Num(p.y); }
std::string PComma(Pt p) { return Num(p.x) + "," + Num(p.y); }

// Point of the quadratic Bézier (a, q, b) at t.
Pt Quad(Pt a, Pt q, Pt b, double t) {
  const double u = 1.0 - t;
  return {u * u * a.x + 2.0 * u * t * q.x + t * t * b.x,
          u * u * a.y + 2.0 * u * t * q.y + t * t * b.y};
}

// The control point that makes the quadratic from a to b pass through `mid` at t = 1/2.
Pt ControlThrough(Pt a, Pt mid, Pt b) {
  return {2.0 * mid.x - 0.5 * (a.x + b.x), 2.0 * mid.y - 0.5 * (a.y + b.y)};
}

double Clamp(double v, double lo, double hi, double if_nan) {
  if (std::isnan(v)) return if_nan;
  return std::clamp(v, lo, hi) + 0.0;  // + 0.0 turns −0 into 0
}

bool IsSafeColour(std::string_view c) {
  if (c.empty() || c == "none") return true;
  if (c[0] == '#') {
    if (c.size() != 4 && c.size() != 7) return false;
    return std::all_of(c.begin() + 1, c.end(),
                       [](char ch) { return std::isxdigit(static_cast<unsigned char>(ch)); });
  }
  if (c.size() > 32) return false;
  return std::all_of(c.begin(), c.end(),
                     [](char ch) { return (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z'); });
}

// The outer contour of a lip: the inner curve (a, q, b) pushed away from the opening by a
// thickness that is zero at the corners, `peak` in between and `centre` at the middle (the
// cupid's bow of the upper lip), as a polyline from a to b. `direction` is −1 for the upper
// lip (up on screen) and +1 for the lower lip.
std::string OuterLipPolyline(Pt a, Pt q, Pt b, double peak, double centre, double direction) {
  std::string d;
  for (int i = 1; i < kLipSamples; ++i) {
    const double t = static_cast<double>(i) / kLipSamples;
    const Pt p = Quad(a, q, b, t);
    const double envelope = std::pow(std::sin(std::numbers::pi * t), 0.6);
    const double bow = std::exp(-std::pow((t - 0.5) / 0.07, 2.0));
    const double thickness = envelope * (peak + (centre - peak) * bow);
    d += " L " + P({p.x, p.y + direction * thickness});
  }
  d += " L " + P(b);
  return d;
}

}  // namespace

Status ValidateFaceSvgInput(const FaceSvgInput& point) {
  const auto& a = point.lip_corner_angle;
  const auto& e = point.lip_corner_extension;
  const auto& d = point.dental_show;
  if (!std::isfinite(a))
    return Status::InvalidArgument("must be a finite number", "lip_corner_angle");
  if (a < -FaceSvgLimits::kMaxAbsAngle || a > FaceSvgLimits::kMaxAbsAngle) {
    return Status::InvalidArgument("must be in [-60, 60] degrees", "lip_corner_angle");
  }
  if (!std::isfinite(e)) {
    return Status::InvalidArgument("must be a finite number", "lip_corner_extension");
  }
  if (e <= 0.0 || e > FaceSvgLimits::kMaxExtension) {
    return Status::InvalidArgument("must be in (0, 1.5] (a fraction of the IPD)",
                                   "lip_corner_extension");
  }
  if (!std::isfinite(d)) return Status::InvalidArgument("must be a finite number", "dental_show");
  if (d < 0.0 || d > FaceSvgLimits::kMaxDentalShow) {
    return Status::InvalidArgument("must be in [0, 1] (a fraction of the IPD)", "dental_show");
  }
  return Status::Ok();
}

Status ValidateFaceSvgOptions(const FaceSvgOptions& options) {
  if (options.size_px < FaceSvgLimits::kMinSizePx || options.size_px > FaceSvgLimits::kMaxSizePx) {
    return Status::InvalidArgument("must be an integer in [16, 4096] (pixels)", "size");
  }
  if (options.title.size() > FaceSvgLimits::kMaxTextBytes) {
    return Status::InvalidArgument("must be at most 200 bytes", "title");
  }
  if (!IsValidUtf8(options.title)) return Status::InvalidArgument("must be UTF-8", "title");
  if (options.label.size() > FaceSvgLimits::kMaxTextBytes) {
    return Status::InvalidArgument("must be at most 200 bytes", "label");
  }
  if (!IsValidUtf8(options.label)) return Status::InvalidArgument("must be UTF-8", "label");
  if (!IsSafeColour(options.background)) {
    return Status::InvalidArgument("must be \"none\", #rgb, #rrggbb or a colour keyword",
                                   "background");
  }
  return Status::Ok();
}

std::string XmlEscape(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  std::size_t i = 0;
  while (i < text.size()) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c >= 0x80) {
      // Copy one UTF-8 sequence if it is valid, else U+FFFD for the byte.
      std::size_t len = (c & 0xE0) == 0xC0   ? 2
                        : (c & 0xF0) == 0xE0 ? 3
                        : (c & 0xF8) == 0xF0 ? 4
                                             : 0;
      if (len != 0 && i + len <= text.size() &&
          IsValidUtf8(std::string_view(text).substr(i, len))) {
        out.append(text, i, len);
        i += len;
      } else {
        out += "\xEF\xBF\xBD";
        ++i;
      }
      continue;
    }
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&apos;";
        break;
      default:
        if (c >= 0x20 || c == '\t' || c == '\n') out += static_cast<char>(c);
        break;
    }
    ++i;
  }
  return out;
}

namespace {

// The face's geometry in viewBox units, from a clamped facial-space point (DESIGN §2 in the
// frontal plane: x̂ = +x, towards the character's left; ŷ = −y).
struct FaceGeometry {
  double angle_deg = 0.0;
  double extension = 0.0;
  double dental = 0.0;
  double a = 0.0;      // the lip-corner angle in radians
  double gap = 0.0;    // |U − L|
  double reach = 0.0;  // |C − M|
  Pt upper, lower, centre, corner_left, corner_right, pupil_left, pupil_right;
  Pt q_upper, q_lower;  // control points of the opening's upper and lower inner contours
  std::string opening;  // the opening: C_r → (through U) → C_l → (through L) → C_r
  double upper_lip = 0.13 * kIpd;
  double lower_lip = 0.17 * kIpd;
  double chin_y = 0.0;
};

FaceGeometry Layout(const FaceSvgInput& point) {
  const FaceSvgInput def;
  FaceGeometry g;
  g.angle_deg = Clamp(point.lip_corner_angle, -FaceSvgLimits::kMaxAbsAngle,
                      FaceSvgLimits::kMaxAbsAngle, def.lip_corner_angle);
  g.extension = Clamp(point.lip_corner_extension, 1e-3, FaceSvgLimits::kMaxExtension,
                      def.lip_corner_extension);
  g.dental = Clamp(point.dental_show, 0.0, FaceSvgLimits::kMaxDentalShow, def.dental_show);
  g.a = g.angle_deg * std::numbers::pi / 180.0;
  g.gap = g.dental * kIpd;
  g.upper = {kCx, kUpperLipY};
  g.lower = {kCx, kUpperLipY + g.gap};
  g.centre = {kCx, kUpperLipY + 0.5 * g.gap};  // M
  g.reach = g.extension * kIpd;
  g.corner_left = {g.centre.x + g.reach * std::cos(g.a), g.centre.y - g.reach * std::sin(g.a)};
  g.corner_right = {g.centre.x - g.reach * std::cos(g.a), g.centre.y - g.reach * std::sin(g.a)};
  g.pupil_left = {kCx + 0.5 * kIpd, kEyeY};
  g.pupil_right = {kCx - 0.5 * kIpd, kEyeY};
  g.q_upper = ControlThrough(g.corner_right, g.upper, g.corner_left);
  g.q_lower = ControlThrough(g.corner_left, g.lower, g.corner_right);
  g.opening = "M " + P(g.corner_right) + " Q " + P(g.q_upper) + " " + P(g.corner_left) + " Q " +
              P(g.q_lower) + " " + P(g.corner_right) + " Z";
  g.chin_y = std::clamp(g.lower.y + g.lower_lip + 0.42 * kIpd, kChinMinY, kChinMaxY);
  return g;
}

void AppendHeader(const FaceGeometry& g, const FaceSvgOptions& options, std::string& s) {
  const int size_px =
      std::clamp(options.size_px, FaceSvgLimits::kMinSizePx, FaceSvgLimits::kMaxSizePx);
  const int height_px = (size_px * 5 + 2) / 4;
  std::string title = options.title;
  if (title.empty()) {
    char buf[160];
    std::snprintf(buf, sizeof buf,
                  "Face: lip corner angle %.2f\xC2\xB0, extension %.3f, dental show %.3f",
                  g.angle_deg, g.extension, g.dental);
    title = buf;
  }
  s += "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
  s += "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + std::to_string(size_px) +
       "\" height=\"" + std::to_string(height_px) + "\" viewBox=\"0 0 " + Num(kViewW) + " " +
       Num(kViewH) + "\" role=\"img\" aria-labelledby=\"face-title\"";
  s += " data-lip-corner-angle=\"" + Num(g.angle_deg) + "\" data-lip-corner-extension=\"" +
       Num(g.extension) + "\" data-dental-show=\"" + Num(g.dental) + "\">\n";
  s += "<title id=\"face-title\">" + XmlEscape(title) + "</title>\n";
  s += "<defs><clipPath id=\"mouth-clip\"><path d=\"" + g.opening + "\"/></clipPath></defs>\n";
  if (!options.background.empty() && options.background != "none") {
    s += "<rect id=\"background\" x=\"0\" y=\"0\" width=\"200\" height=\"250\" fill=\"" +
         XmlEscape(options.background) + "\"/>\n";
  }
}

// Head: hair behind, ears, neck, a skull joined to a jaw that follows the chin, fringe; then
// cheeks that rise a little with the corners (decoration only; not part of the geometry).
void AppendHead(const FaceGeometry& g, std::string& s) {
  const double chin_y = g.chin_y;
  s += "<path id=\"hair-back\" fill=\"" + std::string(kHair) +
       "\" d=\"M 26 112 C 20 40 60 18 102 20 C 146 20 182 42 174 112 Z\"/>\n";
  s += "<g id=\"head\" stroke=\"" + std::string(kSkinLine) + "\" stroke-width=\"1.6\" fill=\"" +
       kSkin + "\">\n";
  s += "<path id=\"neck\" d=\"M 76 " + Num(chin_y - 30) + " L 74 250 L 126 250 L 124 " +
       Num(chin_y - 30) + " Z\"/>\n";
  s += "<ellipse id=\"ear-right\" cx=\"27\" cy=\"" + Num(kEyeY + 14) + "\" rx=\"10\" ry=\"17\"/>\n";
  s += "<ellipse id=\"ear-left\" cx=\"173\" cy=\"" + Num(kEyeY + 14) + "\" rx=\"10\" ry=\"17\"/>\n";
  s += "<path id=\"face-outline\" d=\"M 28 " + Num(kEyeY + 6) + " C 28 28 172 28 172 " +
       Num(kEyeY + 6) + " C 172 " + Num(chin_y - 50) + " 140 " + Num(chin_y) + " 100 " +
       Num(chin_y) + " C 60 " + Num(chin_y) + " 28 " + Num(chin_y - 50) + " 28 " + Num(kEyeY + 6) +
       " Z\"/>\n";
  s += "</g>\n";
  s += "<path id=\"hair\" fill=\"" + std::string(kHair) +
       "\" d=\"M 26 104 C 20 40 60 18 102 20 C 146 20 182 42 174 104 C 168 80 160 64 150 56 C "
       "124 64 84 62 58 52 C 42 62 32 80 26 104 Z\"/>\n";
  const double cheek_y = kEyeY + 0.62 * kIpd - 0.12 * kIpd * std::max(0.0, std::sin(g.a));
  s += "<g id=\"cheeks\" fill=\"#eb8f86\" fill-opacity=\"0.35\">";
  s += "<ellipse cx=\"" + Num(kCx - 0.92 * kIpd) + "\" cy=\"" + Num(cheek_y) +
       "\" rx=\"13\" ry=\"8\"/>";
  s += "<ellipse cx=\"" + Num(kCx + 0.92 * kIpd) + "\" cy=\"" + Num(cheek_y) +
       "\" rx=\"13\" ry=\"8\"/></g>\n";
}

// Eyes and brows, all scaled by the IPD; then the nose.
void AppendEyesAndNose(const FaceGeometry& g, std::string& s) {
  s += "<g id=\"eyes\">\n";
  const Pt pupils[2] = {g.pupil_right, g.pupil_left};
  const char* names[2] = {"right", "left"};
  for (int i = 0; i < 2; ++i) {
    const Pt p = pupils[i];
    const double side = i == 0 ? -1.0 : 1.0;
    s += "<path id=\"brow-" + std::string(names[i]) + "\" fill=\"none\" stroke=\"" + kHair +
         "\" stroke-width=\"3.2\" stroke-linecap=\"round\" d=\"M " +
         P({p.x - side * 0.26 * kIpd, p.y - 0.30 * kIpd}) + " Q " +
         P({p.x + side * 0.02 * kIpd, p.y - 0.44 * kIpd}) + " " +
         P({p.x + side * 0.30 * kIpd, p.y - 0.33 * kIpd}) + "\"/>\n";
    s += "<ellipse id=\"eye-" + std::string(names[i]) + "\" cx=\"" + Num(p.x) + "\" cy=\"" +
         Num(p.y) + "\" rx=\"" + Num(0.25 * kIpd) + "\" ry=\"" + Num(0.15 * kIpd) +
         "\" fill=\"#ffffff\" stroke=\"" + kSkinLine + "\" stroke-width=\"1.2\"/>\n";
    s += "<circle id=\"iris-" + std::string(names[i]) + "\" cx=\"" + Num(p.x) + "\" cy=\"" +
         Num(p.y) + "\" r=\"" + Num(0.12 * kIpd) + "\" fill=\"" + kIris + "\"/>\n";
    s += "<circle id=\"pupil-" + std::string(names[i]) + "\" cx=\"" + Num(p.x) + "\" cy=\"" +
         Num(p.y) + "\" r=\"" + Num(0.055 * kIpd) + "\" fill=\"#111111\"/>\n";
    s += "<circle cx=\"" + Num(p.x + 0.035 * kIpd) + "\" cy=\"" + Num(p.y - 0.04 * kIpd) +
         "\" r=\"" + Num(0.022 * kIpd) + "\" fill=\"#ffffff\"/>\n";
  }
  s += "</g>\n";
  s += "<path id=\"nose\" fill=\"none\" stroke=\"" + std::string(kSkinLine) +
       "\" stroke-width=\"1.8\" stroke-linecap=\"round\" d=\"M 97 " + Num(kEyeY + 8) + " Q 93 " +
       Num(kEyeY + 32) + " 89 " + Num(kEyeY + 40) + " Q 92 " + Num(kEyeY + 47) + " 100 " +
       Num(kEyeY + 47) + " Q 108 " + Num(kEyeY + 47) + " 111 " + Num(kEyeY + 40) + "\"/>\n";
}

// Teeth clipped to the opening: upper teeth hang from the upper lip; the lower row and the
// tongue show when the mouth is wide open.
void AppendTeeth(const FaceGeometry& g, std::string& s) {
  const double upper_teeth = std::min(0.16 * kIpd, 0.72 * g.gap);
  const Pt tu_r{g.corner_right.x, g.corner_right.y + upper_teeth};
  const Pt tu_l{g.corner_left.x, g.corner_left.y + upper_teeth};
  const Pt tq{g.q_upper.x, g.q_upper.y + upper_teeth};
  s += "<g id=\"teeth\" clip-path=\"url(#mouth-clip)\" data-upper-height=\"" + Num(upper_teeth) +
       "\">\n";
  if (g.gap > 0.22 * kIpd) {
    s += "<ellipse id=\"tongue\" cx=\"" + Num(kCx) + "\" cy=\"" + Num(g.lower.y) + "\" rx=\"" +
         Num(0.8 * g.reach) + "\" ry=\"" + Num(0.35 * g.gap) + "\" fill=\"" + kTongue + "\"/>\n";
    const double lower_teeth = std::min(0.10 * kIpd, 0.25 * g.gap);
    const Pt ql{g.q_lower.x, g.q_lower.y - lower_teeth};
    s += "<path id=\"teeth-lower\" fill=\"" + std::string(kTooth) + "\" stroke=\"" + kToothLine +
         "\" stroke-width=\"0.8\" d=\"M " + P(g.corner_left) + " Q " + P(g.q_lower) + " " +
         P(g.corner_right) + " L " + P({g.corner_right.x, g.corner_right.y - lower_teeth}) + " Q " +
         P(ql) + " " + P({g.corner_left.x, g.corner_left.y - lower_teeth}) + " Z\"/>\n";
  }
  s += "<path id=\"teeth-upper\" fill=\"" + std::string(kTooth) + "\" stroke=\"" + kToothLine +
       "\" stroke-width=\"0.8\" d=\"M " + P(g.corner_right) + " Q " + P(g.q_upper) + " " +
       P(g.corner_left) + " L " + P(tu_l) + " Q " + P(tq) + " " + P(tu_r) + " Z\"/>\n";
  // Gaps between the upper teeth: short vertical strokes, widest at the incisors.
  s += "<g id=\"teeth-gaps\" stroke=\"" + std::string(kToothLine) + "\" stroke-width=\"0.9\">";
  const double tooth_w = 0.105 * kIpd;
  for (int k = -4; k <= 4; ++k) {
    const double x = kCx + k * tooth_w;
    if (std::abs(x - kCx) >= g.reach * std::abs(std::cos(g.a)) * 0.92) continue;
    // Where the upper inner contour is at this x (solve the symmetric quadratic for t).
    const double half = g.corner_left.x - kCx;
    const double t = half > 0.0 ? 0.5 + 0.5 * (x - kCx) / half : 0.5;
    const Pt top = Quad(g.corner_right, g.q_upper, g.corner_left, std::clamp(t, 0.0, 1.0));
    s += "<line x1=\"" + Num(x) + "\" y1=\"" + Num(top.y - 1.0) + "\" x2=\"" + Num(x) + "\" y2=\"" +
         Num(top.y + upper_teeth + 1.0) + "\"/>";
  }
  s += "</g>\n</g>\n";
}

// Mouth: the opening (dark), teeth clipped to it, then the lips around it.
void AppendMouth(const FaceGeometry& g, std::string& s) {
  s += "<g id=\"mouth\" data-corner-left=\"" + PComma(g.corner_left) + "\" data-corner-right=\"" +
       PComma(g.corner_right) + "\" data-upper-lip=\"" + PComma(g.upper) + "\" data-lower-lip=\"" +
       PComma(g.lower) + "\" data-ipd=\"" + Num(kIpd) + "\">\n";
  s += "<path id=\"mouth-opening\" d=\"" + g.opening + "\" fill=\"" + kMouthInside +
       "\" stroke=\"" + kLipLine + "\" stroke-width=\"1.4\" stroke-linejoin=\"round\"/>\n";
  if (g.dental > 0.0) AppendTeeth(g, s);
  s += "<path id=\"lip-upper\" fill=\"" + std::string(kLip) + "\" stroke=\"" + kLipLine +
       "\" stroke-width=\"1.2\" stroke-linejoin=\"round\" d=\"M " + P(g.corner_right) +
       OuterLipPolyline(g.corner_right, g.q_upper, g.corner_left, g.upper_lip, 0.7 * g.upper_lip,
                        -1.0) +
       " Q " + P(g.q_upper) + " " + P(g.corner_right) + " Z\"/>\n";
  s += "<path id=\"lip-lower\" fill=\"" + std::string(kLip) + "\" stroke=\"" + kLipLine +
       "\" stroke-width=\"1.2\" stroke-linejoin=\"round\" d=\"M " + P(g.corner_left) +
       OuterLipPolyline(g.corner_left, g.q_lower, g.corner_right, g.lower_lip, g.lower_lip, 1.0) +
       " Q " + P(g.q_lower) + " " + P(g.corner_left) + " Z\"/>\n";
  s += "<circle id=\"corner-left\" cx=\"" + Num(g.corner_left.x) + "\" cy=\"" +
       Num(g.corner_left.y) + "\" r=\"1.1\" fill=\"" + kLipLine + "\"/>\n";
  s += "<circle id=\"corner-right\" cx=\"" + Num(g.corner_right.x) + "\" cy=\"" +
       Num(g.corner_right.y) + "\" r=\"1.1\" fill=\"" + kLipLine + "\"/>\n";
  s += "</g>\n";
}

}  // namespace

std::string RenderFaceSvg(const FaceSvgInput& point, const FaceSvgOptions& options) {
  const FaceGeometry g = Layout(point);
  std::string s;
  s.reserve(8192);
  AppendHeader(g, options, s);
  AppendHead(g, s);
  AppendEyesAndNose(g, s);
  AppendMouth(g, s);
  if (!options.label.empty()) {
    s += "<text id=\"label\" x=\"100\" y=\"244\" text-anchor=\"middle\" "
         "font-family=\"sans-serif\" font-size=\"12\" fill=\"#333333\" stroke=\"#ffffff\" "
         "stroke-width=\"3\" paint-order=\"stroke\">" +
         XmlEscape(options.label) + "</text>\n";
  }
  s += "</svg>\n";
  return s;
}

}  // namespace smiled::server
