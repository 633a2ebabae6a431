// Tests for server/render/face_svg: the SVG is well-formed XML (checked by a small strict
// parser below), and the facial-space features recomputed from the drawn coordinates as
// DESIGN §2 defines them equal the input.
#include "server/render/face_svg.h"

#include <catch2/catch.hpp>

#include "server/web/web_routes.h"

#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <numbers>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

namespace smiled::server {
namespace {

// ---- a tiny strict XML 1.0 well-formedness checker ------------------------------------
// Accepts: an optional XML declaration, comments, one root element, nested elements with
// unique double- or single-quoted attributes, character data with the five predefined
// entities and numeric character references. Rejects everything else (no DTDs, no CDATA,
// no processing instructions after the declaration, no stray '<' or '&').

struct XmlElement {
  std::string name;
  std::map<std::string, std::string> attrs;
  std::string text;  // concatenated character data directly inside the element (decoded)
  std::vector<XmlElement> children;
};

class XmlParser {
 public:
  explicit XmlParser(std::string_view doc) : s_(doc) {}

  // The root element, or nullopt with error() set.
  std::optional<XmlElement> Parse() {
    if (s_.substr(0, 5) == "<?xml") {
      const auto end = s_.find("?>");
      if (end == std::string_view::npos) return Fail("unterminated XML declaration");
      pos_ = end + 2;
    }
    SkipMisc();
    XmlElement root;
    if (!Element(root)) return std::nullopt;
    SkipMisc();
    if (pos_ != s_.size()) return Fail("content after the root element");
    return root;
  }
  const std::string& error() const { return error_; }

 private:
  std::nullopt_t Fail(std::string why) {
    if (error_.empty()) error_ = why + " at byte " + std::to_string(pos_);
    return std::nullopt;
  }
  bool Failb(std::string why) {
    Fail(std::move(why));
    return false;
  }
  bool AtEnd() const { return pos_ >= s_.size(); }
  char Peek() const { return AtEnd() ? '\0' : s_[pos_]; }
  static bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }
  void SkipSpace() {
    while (!AtEnd() && IsSpace(s_[pos_])) ++pos_;
  }
  void SkipMisc() {
    for (;;) {
      SkipSpace();
      if (s_.substr(pos_, 4) == "<!--") {
        const auto end = s_.find("-->", pos_ + 4);
        if (end == std::string_view::npos) return;
        pos_ = end + 3;
      } else {
        return;
      }
    }
  }
  static bool NameStart(char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_' || c == ':';
  }
  static bool NameChar(char c) {
    return NameStart(c) || (c >= '0' && c <= '9') || c == '-' || c == '.';
  }
  bool Name(std::string& out) {
    if (!NameStart(Peek())) return Failb("expected a name");
    const auto start = pos_;
    while (!AtEnd() && NameChar(s_[pos_])) ++pos_;
    out = std::string(s_.substr(start, pos_ - start));
    return true;
  }
  // Decodes character data up to (not including) `stop`; rejects '<' and bare '&'.
  bool CharData(char stop, std::string& out) {
    while (!AtEnd() && s_[pos_] != stop) {
      const char c = s_[pos_];
      if (c == '<' && stop != '<') return Failb("'<' in an attribute value");
      if (c == '&') {
        const auto semi = s_.find(';', pos_);
        if (semi == std::string_view::npos) return Failb("unterminated entity");
        const std::string_view ent = s_.substr(pos_ + 1, semi - pos_ - 1);
        if (ent == "amp") {
          out += '&';
        } else if (ent == "lt") {
          out += '<';
        } else if (ent == "gt") {
          out += '>';
        } else if (ent == "quot") {
          out += '"';
        } else if (ent == "apos") {
          out += '\'';
        } else if (ent.size() > 1 && ent[0] == '#') {
          out += '?';  // numeric references: checked for shape only
          for (std::size_t i = 1; i < ent.size(); ++i) {
            const char d = ent[i];
            const bool ok = (d >= '0' && d <= '9') || (i == 1 && d == 'x') ||
                            (ent[1] == 'x' && ((d >= 'a' && d <= 'f') || (d >= 'A' && d <= 'F')));
            if (!ok) return Failb("bad character reference");
          }
        } else {
          return Failb("unknown entity &" + std::string(ent) + ";");
        }
        pos_ = semi + 1;
        continue;
      }
      const auto u = static_cast<unsigned char>(c);
      if (u < 0x20 && c != '\t' && c != '\n' && c != '\r') return Failb("control character");
      out += c;
      ++pos_;
    }
    return true;
  }
  bool Element(XmlElement& el) {
    if (Peek() != '<') return Failb("expected '<'");
    ++pos_;
    if (!Name(el.name)) return false;
    for (;;) {
      const bool had_space = IsSpace(Peek());
      SkipSpace();
      if (Peek() == '/') {
        ++pos_;
        if (Peek() != '>') return Failb("expected '>' after '/'");
        ++pos_;
        return true;
      }
      if (Peek() == '>') {
        ++pos_;
        break;
      }
      if (!had_space) return Failb("attributes must be separated by white space");
      std::string attr;
      if (!Name(attr)) return false;
      SkipSpace();
      if (Peek() != '=') return Failb("expected '='");
      ++pos_;
      SkipSpace();
      const char q = Peek();
      if (q != '"' && q != '\'') return Failb("attribute value must be quoted");
      ++pos_;
      std::string value;
      if (!CharData(q, value)) return false;
      if (AtEnd()) return Failb("unterminated attribute value");
      ++pos_;
      if (!el.attrs.emplace(attr, value).second) return Failb("duplicate attribute " + attr);
    }
    // Content.
    for (;;) {
      if (!CharData('<', el.text)) return false;
      if (AtEnd()) return Failb("unclosed element <" + el.name + ">");
      if (s_.substr(pos_, 4) == "<!--") {
        const auto end = s_.find("-->", pos_ + 4);
        if (end == std::string_view::npos) return Failb("unterminated comment");
        pos_ = end + 3;
        continue;
      }
      if (s_.substr(pos_, 2) == "</") {
        pos_ += 2;
        std::string closing;
        if (!Name(closing)) return false;
        if (closing != el.name) return Failb("</" + closing + "> closes <" + el.name + ">");
        SkipSpace();
        if (Peek() != '>') return Failb("expected '>'");
        ++pos_;
        return true;
      }
      if (s_.substr(pos_, 2) == "<!" || s_.substr(pos_, 2) == "<?") {
        return Failb("DTD, CDATA or processing instruction");
      }
      el.children.emplace_back();
      if (!Element(el.children.back())) return false;
    }
  }

  std::string_view s_;
  std::size_t pos_ = 0;
  std::string error_;
};

XmlElement ParseOrFail(const std::string& svg) {
  XmlParser parser(svg);
  auto root = parser.Parse();
  INFO(parser.error());
  REQUIRE(root.has_value());
  return *root;
}

const XmlElement* FindById(const XmlElement& el, std::string_view id) {
  const auto it = el.attrs.find("id");
  if (it != el.attrs.end() && it->second == id) return &el;
  for (const auto& child : el.children) {
    if (const auto* found = FindById(child, id)) return found;
  }
  return nullptr;
}

// Every id is unique (clip-path references depend on it).
void CollectIds(const XmlElement& el, std::map<std::string, int>& ids) {
  if (auto it = el.attrs.find("id"); it != el.attrs.end()) ++ids[it->second];
  for (const auto& child : el.children) CollectIds(child, ids);
}

// ---- geometry recomputed from the drawing ---------------------------------------------

struct V2 {
  double x = 0, y = 0;
};
V2 operator+(V2 a, V2 b) { return {a.x + b.x, a.y + b.y}; }
V2 operator-(V2 a, V2 b) { return {a.x - b.x, a.y - b.y}; }
V2 operator*(double k, V2 a) { return {k * a.x, k * a.y}; }
double Dot(V2 a, V2 b) { return a.x * b.x + a.y * b.y; }
double Norm(V2 a) { return std::hypot(a.x, a.y); }

double Attr(const XmlElement& el, const std::string& name) {
  const auto it = el.attrs.find(name);
  REQUIRE(it != el.attrs.end());
  return std::stod(it->second);
}

struct Measured {
  double angle = 0, extension = 0, dental = 0;
  double angle_right = 0, extension_right = 0;  // the mirrored right corner
  double gap_units = 0;                         // |U − L| in viewBox units
  bool teeth = false;
};

// Reads the pupils and the opening path "M Cr Q qu Cl Q ql Cr Z" and applies DESIGN §2
// in the frontal plane: SVG y grows downwards, so the rig's up direction is (0, −1).
Measured Measure(const std::string& svg) {
  const XmlElement root = ParseOrFail(svg);
  REQUIRE(root.name == "svg");
  REQUIRE(root.attrs.at("xmlns") == "http://www.w3.org/2000/svg");
  std::map<std::string, int> ids;
  CollectIds(root, ids);
  for (const auto& [id, count] : ids) {
    INFO(id);
    CHECK(count == 1);
  }
  const auto* pl = FindById(root, "pupil-left");
  const auto* pr = FindById(root, "pupil-right");
  const auto* opening = FindById(root, "mouth-opening");
  REQUIRE(pl != nullptr);
  REQUIRE(pr != nullptr);
  REQUIRE(opening != nullptr);
  const V2 p_l{Attr(*pl, "cx"), Attr(*pl, "cy")};
  const V2 p_r{Attr(*pr, "cx"), Attr(*pr, "cy")};

  std::istringstream d(opening->attrs.at("d"));
  std::string m, q1, q2, z;
  V2 c_r, qu, c_l, ql, c_r2;
  d >> m >> c_r.x >> c_r.y >> q1 >> qu.x >> qu.y >> c_l.x >> c_l.y >> q2 >> ql.x >> ql.y >>
      c_r2.x >> c_r2.y >> z;
  REQUIRE(!d.fail());
  REQUIRE(m == "M");
  REQUIRE(q1 == "Q");
  REQUIRE(q2 == "Q");
  REQUIRE(z == "Z");
  CHECK(c_r2.x == c_r.x);
  CHECK(c_r2.y == c_r.y);
  // The Béziers' points at t = 1/2: the inner-lip midpoints U and L.
  const V2 u = 0.25 * c_r + 0.5 * qu + 0.25 * c_l;
  const V2 l = 0.25 * c_l + 0.5 * ql + 0.25 * c_r;

  const double ipd = Norm(p_l - p_r);
  REQUIRE(ipd > 0);
  const V2 x_hat = (1.0 / ipd) * (p_l - p_r);
  const V2 up{0.0, -1.0};
  V2 y_hat = up - Dot(up, x_hat) * x_hat;
  y_hat = (1.0 / Norm(y_hat)) * y_hat;
  const V2 mid = 0.5 * (u + l);
  const V2 v = c_l - mid;
  const V2 vr = c_r - mid;
  Measured out;
  out.angle = std::atan2(Dot(v, y_hat), Dot(v, x_hat)) * 180.0 / std::numbers::pi;
  out.extension = Norm(v) / ipd;
  out.dental = Norm(u - l) / ipd;
  // The right corner, seen with the lateral axis mirrored.
  out.angle_right = std::atan2(Dot(vr, y_hat), -Dot(vr, x_hat)) * 180.0 / std::numbers::pi;
  out.extension_right = Norm(vr) / ipd;
  out.gap_units = Norm(u - l);
  out.teeth = FindById(root, "teeth") != nullptr;
  return out;
}

void CheckRoundTrip(const FaceSvgInput& in) {
  INFO("angle " << in.lip_corner_angle << " extension " << in.lip_corner_extension << " dental "
                << in.dental_show);
  REQUIRE(ValidateFaceSvgInput(in).ok());
  const Measured got = Measure(RenderFaceSvg(in));
  CHECK(got.angle == Approx(in.lip_corner_angle).margin(1e-3));
  CHECK(got.extension == Approx(in.lip_corner_extension).margin(1e-3));
  CHECK(got.dental == Approx(in.dental_show).margin(1e-3));
  CHECK(got.angle_right == Approx(in.lip_corner_angle).margin(1e-3));
  CHECK(got.extension_right == Approx(in.lip_corner_extension).margin(1e-3));
  CHECK(got.teeth == (in.dental_show > 0.0));
}

}  // namespace

TEST_CASE("face_svg: the output is well-formed XML with unique ids", "[face_svg]") {
  const std::string svg = RenderFaceSvg({8.0, 0.46, 0.16});
  const XmlElement root = ParseOrFail(svg);
  CHECK(root.name == "svg");
  CHECK(root.attrs.at("viewBox") == "0 0 200 250");
  CHECK(root.attrs.at("width") == "240");
  CHECK(root.attrs.at("height") == "300");
  CHECK(svg.rfind("<?xml version=\"1.0\" encoding=\"UTF-8\"?>", 0) == 0);
  const auto* title = FindById(root, "face-title");
  REQUIRE(title != nullptr);
  CHECK(title->name == "title");
  CHECK(title->text.find("lip corner angle 8.00") != std::string::npos);
  // No script or foreign content: the image is served to browsers.
  CHECK(svg.find("<script") == std::string::npos);
  CHECK(svg.find("href") == std::string::npos);
}

TEST_CASE("face_svg: the checker itself rejects malformed XML", "[face_svg]") {
  const char* bad[] = {
      "<svg>",
      "<svg></g>",
      "<svg a=\"1\" a=\"2\"/>",
      "<svg a=1/>",
      "<svg>&bogus;</svg>",
      "<svg>a & b</svg>",
      "<svg a=\"<\"/>",
      "<svg/><svg/>",
      "<svg><g></svg></g>",
      "<svg a=\"1\"b=\"2\"/>",
  };
  for (const char* doc : bad) {
    INFO(doc);
    XmlParser parser(doc);
    CHECK_FALSE(parser.Parse().has_value());
  }
  XmlParser good(
      "<?xml version=\"1.0\"?>\n<svg a='1' b=\"&lt;&#38;&#x26;\"><!-- c --><g/>t</svg>\n");
  CHECK(good.Parse().has_value());
}

TEST_CASE("face_svg: the DESIGN §2 facecap points round-trip through the drawing", "[face_svg]") {
  CheckRoundTrip({-1.66, 0.3525, 0.0027});  // neutral
  CheckRoundTrip({6.08, 0.4854, 0.0021});   // both smile shapes at 1
  CheckRoundTrip({11.38, 0.4667, 0.2004});  // smiles at 1 with jawOpen 0.3
}

TEST_CASE("face_svg: the default 4x4x4 sweep round-trips", "[face_svg]") {
  for (double angle : {-8.0, 0.0, 8.0, 16.0}) {
    for (double extension : {0.34, 0.40, 0.46, 0.52}) {
      for (double dental : {0.0, 0.08, 0.16, 0.24}) CheckRoundTrip({angle, extension, dental});
    }
  }
}

TEST_CASE("face_svg: random and extreme points inside the limits round-trip", "[face_svg]") {
  std::mt19937_64 rng(20170202);
  std::uniform_real_distribution<double> angle(-60.0, 60.0);
  std::uniform_real_distribution<double> extension(0.1, 1.5);
  std::uniform_real_distribution<double> dental(0.0, 1.0);
  for (int i = 0; i < 200; ++i) CheckRoundTrip({angle(rng), extension(rng), dental(rng)});
  CheckRoundTrip({-60.0, 1.5, 1.0});
  CheckRoundTrip({60.0, 1.5, 1.0});
  CheckRoundTrip({60.0, 0.1, 0.0});
  CheckRoundTrip({0.0, 1.5, 0.0});
}

TEST_CASE("face_svg: teeth show iff dental_show > 0 and the lip gap is proportional",
          "[face_svg]") {
  CHECK_FALSE(Measure(RenderFaceSvg({8.0, 0.46, 0.0})).teeth);
  CHECK(Measure(RenderFaceSvg({8.0, 0.46, 1e-4})).teeth);
  CHECK(Measure(RenderFaceSvg({8.0, 0.46, 0.24})).teeth);
  const double unit = Measure(RenderFaceSvg({8.0, 0.46, 0.1})).gap_units / 0.1;
  REQUIRE(unit > 0.0);
  for (double dental : {0.0, 0.02, 0.08, 0.16, 0.24, 0.5, 1.0}) {
    INFO(dental);
    CHECK(Measure(RenderFaceSvg({8.0, 0.46, dental})).gap_units ==
          Approx(unit * dental).margin(1e-3));
    // The gap does not depend on the corners.
    CHECK(Measure(RenderFaceSvg({-20.0, 0.9, dental})).gap_units ==
          Approx(unit * dental).margin(1e-3));
  }
}

TEST_CASE("face_svg: eyes are placed and sized by the IPD", "[face_svg]") {
  const XmlElement root = ParseOrFail(RenderFaceSvg({0.0, 0.4, 0.0}));
  const auto* pl = FindById(root, "pupil-left");
  const auto* pr = FindById(root, "pupil-right");
  const auto* el = FindById(root, "eye-left");
  REQUIRE(pl != nullptr);
  REQUIRE(pr != nullptr);
  REQUIRE(el != nullptr);
  const double ipd = Attr(*pl, "cx") - Attr(*pr, "cx");
  CHECK(ipd > 0.0);  // the character's left eye is on the viewer's right
  CHECK(Attr(*pl, "cy") == Attr(*pr, "cy"));
  CHECK(Attr(*el, "cx") == Attr(*pl, "cx"));
  CHECK(Attr(*el, "rx") == Approx(0.25 * ipd));
  // The face is symmetric about the centre line between the pupils.
  const double centre = 0.5 * (Attr(*pl, "cx") + Attr(*pr, "cx"));
  CHECK(centre == Approx(100.0));
}

TEST_CASE("face_svg: rendering is deterministic", "[face_svg]") {
  const FaceSvgInput in{11.38, 0.4667, 0.2004};
  FaceSvgOptions options;
  options.label = "High";
  options.background = "#ffffff";
  const std::string a = RenderFaceSvg(in, options);
  const std::string b = RenderFaceSvg(in, options);
  CHECK(a == b);
  CHECK(RenderFaceSvg(in) == RenderFaceSvg(in));
  CHECK(RenderFaceSvg(in) != RenderFaceSvg({11.38, 0.4667, 0.2005}));
  // Negative zero and zero draw the same face.
  CHECK(RenderFaceSvg({-0.0, 0.4, 0.0}) == RenderFaceSvg({0.0, 0.4, 0.0}));
}

TEST_CASE("face_svg: options: size, background, title and label are applied and escaped",
          "[face_svg]") {
  FaceSvgOptions options;
  options.size_px = 100;
  options.title = "<script>alert(\"x\")</script> & 'friends' \xC3\xA9";
  options.label = "High < Medium & \"None\"";
  options.background = "#eef";
  REQUIRE(ValidateFaceSvgOptions(options).ok());
  const std::string svg = RenderFaceSvg({8.0, 0.46, 0.08}, options);
  CHECK(svg.find("<script>") == std::string::npos);
  const XmlElement root = ParseOrFail(svg);
  CHECK(root.attrs.at("width") == "100");
  CHECK(root.attrs.at("height") == "125");
  const auto* title = FindById(root, "face-title");
  const auto* label = FindById(root, "label");
  const auto* background = FindById(root, "background");
  REQUIRE(title != nullptr);
  REQUIRE(label != nullptr);
  REQUIRE(background != nullptr);
  CHECK(title->text == options.title);
  CHECK(label->text == options.label);
  CHECK(background->attrs.at("fill") == "#eef");
  // Without label or background neither element is drawn.
  const XmlElement plain = ParseOrFail(RenderFaceSvg({8.0, 0.46, 0.08}));
  CHECK(FindById(plain, "label") == nullptr);
  CHECK(FindById(plain, "background") == nullptr);
}

TEST_CASE("face_svg: XmlEscape escapes markup, drops control bytes, repairs bad UTF-8",
          "[face_svg]") {
  CHECK(XmlEscape("a<b>&\"'") == "a&lt;b&gt;&amp;&quot;&apos;");
  CHECK(XmlEscape(std::string("x\x01y\tz\n", 6)) == "xy\tz\n");
  CHECK(XmlEscape("caf\xC3\xA9") == "caf\xC3\xA9");
  CHECK(XmlEscape("\xFF") == "\xEF\xBF\xBD");
  CHECK(XmlEscape("\xC3") == "\xEF\xBF\xBD");                                  // truncated sequence
  CHECK(XmlEscape("\xC0\xAF") == "\xEF\xBF\xBD\xEF\xBF\xBD");                  // overlong '/'
  CHECK(XmlEscape("\xED\xA0\x80") == "\xEF\xBF\xBD\xEF\xBF\xBD\xEF\xBF\xBD");  // surrogate
}

TEST_CASE("face_svg: invalid inputs are rejected with the field named", "[face_svg]") {
  const double nan = std::nan("");
  const double inf = std::numeric_limits<double>::infinity();
  struct Case {
    FaceSvgInput in;
    const char* field;
  };
  const Case cases[] = {
      {{nan, 0.4, 0.0}, "lip_corner_angle"},      {{inf, 0.4, 0.0}, "lip_corner_angle"},
      {{-inf, 0.4, 0.0}, "lip_corner_angle"},     {{-60.001, 0.4, 0.0}, "lip_corner_angle"},
      {{60.5, 0.4, 0.0}, "lip_corner_angle"},     {{0.0, nan, 0.0}, "lip_corner_extension"},
      {{0.0, inf, 0.0}, "lip_corner_extension"},  {{0.0, 0.0, 0.0}, "lip_corner_extension"},
      {{0.0, -0.1, 0.0}, "lip_corner_extension"}, {{0.0, 1.5001, 0.0}, "lip_corner_extension"},
      {{0.0, 0.4, nan}, "dental_show"},           {{0.0, 0.4, inf}, "dental_show"},
      {{0.0, 0.4, -0.001}, "dental_show"},        {{0.0, 0.4, 1.001}, "dental_show"},
  };
  for (const auto& c : cases) {
    INFO(c.in.lip_corner_angle << " " << c.in.lip_corner_extension << " " << c.in.dental_show);
    const Status st = ValidateFaceSvgInput(c.in);
    CHECK(st.code() == StatusCode::kInvalidArgument);
    CHECK(st.field() == c.field);
    CHECK_FALSE(st.message().empty());
    // Still drawn (clamped), and still well-formed.
    ParseOrFail(RenderFaceSvg(c.in));
  }
  CHECK(ValidateFaceSvgInput({-60.0, 1.5, 1.0}).ok());
  CHECK(ValidateFaceSvgInput({60.0, 1e-9, 0.0}).ok());
}

TEST_CASE("face_svg: invalid options are rejected with the field named", "[face_svg]") {
  const auto field_of = [](FaceSvgOptions o) { return ValidateFaceSvgOptions(o).field(); };
  FaceSvgOptions o;
  CHECK(ValidateFaceSvgOptions(o).ok());
  o.size_px = 15;
  CHECK(field_of(o) == "size");
  o.size_px = 4097;
  CHECK(field_of(o) == "size");
  o = {};
  o.title = std::string(201, 'x');
  CHECK(field_of(o) == "title");
  o.title = "\xFF";
  CHECK(field_of(o) == "title");
  o = {};
  o.label = std::string(201, 'x');
  CHECK(field_of(o) == "label");
  o.label = "\xC3(";
  CHECK(field_of(o) == "label");
  o = {};
  for (const char* colour : {"red;", "url(#x)", "#12", "#12345g", "\"", "rgb(1,2,3)"}) {
    INFO(colour);
    o.background = colour;
    CHECK(field_of(o) == "background");
  }
  for (const char* colour : {"", "none", "#abc", "#AABBCC", "lightblue"}) {
    INFO(colour);
    o.background = colour;
    CHECK(ValidateFaceSvgOptions(o).ok());
  }
}

// ---- the HTTP handlers of server/web (called directly, no socket) -----------------------

namespace {

HttpRequest Get(std::string path, std::multimap<std::string, std::string> query = {}) {
  HttpRequest r;
  r.method = "GET";
  r.path = std::move(path);
  r.query = std::move(query);
  return r;
}

std::string HeaderOf(const HttpResponse& r, const std::string& name) {
  for (const auto& [k, v] : r.headers) {
    if (k == name) return v;
  }
  return {};
}

std::vector<std::string> ErrorPaths(const HttpResponse& r) {
  std::vector<std::string> out;
  const nlohmann::json body = nlohmann::json::parse(r.body);
  for (const auto& e : body.at("errors")) out.push_back(e.at("path"));
  return out;
}

}  // namespace

TEST_CASE("face_svg: ParseStrictDouble accepts plain decimals only", "[face_svg]") {
  CHECK(ParseStrictDouble("8") == 8.0);
  CHECK(ParseStrictDouble("-1.66") == -1.66);
  CHECK(ParseStrictDouble("0.3525") == 0.3525);
  CHECK(ParseStrictDouble("2e-3") == 2e-3);
  CHECK(ParseStrictDouble(".5") == 0.5);
  for (const char* bad : {"", " 1", "1 ", "+1", "1,5", "nan", "NaN", "inf", "-inf", "infinity",
                          "1e999", "0x10", "1.2.3", "5abc", "--1", "e5", "1e"}) {
    INFO(bad);
    CHECK_FALSE(ParseStrictDouble(bad).has_value());
  }
  CHECK_FALSE(ParseStrictDouble(std::string(65, '1')).has_value());
}

TEST_CASE("face_svg: GET /v1/render.svg renders and names every bad field", "[face_svg]") {
  const HttpResponse ok = HandleRenderSvg(Get("/v1/render.svg", {{"lip_corner_angle", "11.38"},
                                                                 {"lip_corner_extension", "0.4667"},
                                                                 {"dental_show", "0.2004"},
                                                                 {"size", "120"}}));
  REQUIRE(ok.status == 200);
  CHECK(ok.content_type == "image/svg+xml; charset=utf-8");
  CHECK(ok.body == RenderFaceSvg({11.38, 0.4667, 0.2004}, FaceSvgOptions{120, "", "", ""}));
  const std::string etag = HeaderOf(ok, "ETag");
  CHECK(etag.size() == 18);
  CHECK(HeaderOf(ok, "Content-Security-Policy").find("default-src 'none'") == 0);
  HttpRequest again = Get("/v1/render.svg", {{"lip_corner_angle", "11.38"},
                                             {"lip_corner_extension", "0.4667"},
                                             {"dental_show", "0.2004"},
                                             {"size", "120"}});
  again.headers.emplace("if-none-match", "W/" + etag);
  CHECK(HandleRenderSvg(again).status == 304);

  const HttpResponse bad = HandleRenderSvg(
      Get("/v1/render.svg",
          {{"lip_corner_angle", "nan"}, {"lip_corner_extension", "0"}, {"background", "url(x)"}}));
  CHECK(bad.status == 422);
  CHECK(bad.content_type.rfind("application/problem+json", 0) == 0);
  CHECK(ErrorPaths(bad) == std::vector<std::string>{"query.lip_corner_angle",
                                                    "query.lip_corner_extension",
                                                    "query.dental_show", "query.background"});
  CHECK(bad.body.find("is required") != std::string::npos);
  const HttpResponse twice = HandleRenderSvg(Get("/v1/render.svg", {{"lip_corner_angle", "1"},
                                                                    {"lip_corner_angle", "2"},
                                                                    {"lip_corner_extension", "0.4"},
                                                                    {"dental_show", "0"}}));
  CHECK(twice.status == 422);
  CHECK(ErrorPaths(twice) == std::vector<std::string>{"query.lip_corner_angle"});
}

TEST_CASE("face_svg: the pages are served with content types, ETags and redirects", "[face_svg]") {
  const HttpResponse index = HandleWebAsset(Get("/survey/"));
  REQUIRE(index.status == 200);
  CHECK(index.content_type == "text/html; charset=utf-8");
  CHECK(index.body.find("<!doctype html>") == 0);
  CHECK(HeaderOf(index, "Cache-Control") == "no-cache");
  CHECK(HeaderOf(index, "Content-Security-Policy").find("default-src 'self'") == 0);
  HttpRequest cond = Get("/survey/index.html");
  cond.headers.emplace("if-none-match", "\"x\", " + HeaderOf(index, "ETag"));
  CHECK(HandleWebAsset(cond).status == 304);
  CHECK(HandleWebAsset(Get("/dashboard/")).status == 200);
  CHECK(HandleWebAsset(Get("/dashboard/dashboard.js")).content_type ==
        "text/javascript; charset=utf-8");
  CHECK(HandleWebAsset(Get("/common/base.css")).content_type == "text/css; charset=utf-8");

  const HttpResponse redirect = HandleWebAsset(Get("/survey", {{"token", "a b&c"}}));
  CHECK(redirect.status == 308);
  CHECK(HeaderOf(redirect, "Location") == "/survey/?token=a%20b%26c");

  for (const char* path : {"/survey/nope.js", "/survey/../survey/index.html", "/common/",
                           "/survey//index.html", "/dashboard/x\\y", "/migrations/0001_init.sql"}) {
    INFO(path);
    const HttpResponse r = HandleWebAsset(Get(path));
    CHECK(r.status == 404);
    CHECK(r.content_type.rfind("application/problem+json", 0) == 0);
  }
  CHECK(ContentTypeFor("a.svg") == "image/svg+xml; charset=utf-8");
  CHECK(ContentTypeFor("noext") == "application/octet-stream");
}

}  // namespace smiled::server
