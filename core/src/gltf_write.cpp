// Smile clips appended to a GLB as morph-weight animations (smiled/gltf_write.h).
//
// The container is split into its JSON chunk, its binary chunk and any later chunks; the
// new float data goes after the binary chunk's bytes (whose length is a multiple of 4 in a
// valid GLB; rounded up here otherwise), the JSON gains the buffer views, accessors and
// animations, and the file is assembled again with both chunks padded to 4 bytes.
#include <bit>
#include <cstring>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <unordered_set>

#include <nlohmann/json.hpp>

#include "smiled/gltf_write.h"

namespace smiled {
namespace {

using Json = nlohmann::json;

static_assert(std::endian::native == std::endian::little, "GLB data is little-endian");

constexpr std::uint32_t kGlbMagic = 0x46546C67;  // "glTF"
constexpr std::uint32_t kChunkJson = 0x4E4F534A;
constexpr std::uint32_t kChunkBin = 0x004E4942;
constexpr int kFloat = 5126;
constexpr std::uint64_t kMaxGlbBytes = std::numeric_limits<std::uint32_t>::max();

std::uint32_t ReadU32(const std::uint8_t* p) {
  std::uint32_t v;
  std::memcpy(&v, p, 4);
  return v;
}

void AppendU32(std::vector<std::uint8_t>* out, std::uint32_t v) {
  std::uint8_t b[4];
  std::memcpy(b, &v, 4);
  out->insert(out->end(), b, b + 4);
}

std::size_t Align4(std::size_t n) { return (n + 3) & ~std::size_t{3}; }

struct Container {
  std::string json_text;
  std::optional<std::vector<std::uint8_t>> bin;  // the binary chunk, when present
  std::vector<std::uint8_t> rest;                // later chunks, header included, verbatim
};

Result<Container> SplitGlb(std::span<const std::uint8_t> glb) {
  if (glb.size() < 12 || ReadU32(glb.data()) != kGlbMagic) {
    return Unexpected(Status::InvalidArgument("not a GLB (no 'glTF' header)", "glb"));
  }
  if (ReadU32(glb.data() + 4) != 2) {
    return Unexpected(Status::Unimplemented("only glTF 2.0 binaries are supported", "glb"));
  }
  const std::uint64_t length = ReadU32(glb.data() + 8);
  if (length > glb.size() || length < 12) {
    return Unexpected(Status::DataLoss("the GLB header's length does not match its bytes"));
  }
  Container c;
  bool have_json = false;
  std::size_t at = 12;
  while (at < length) {
    if (length - at < 8) return Unexpected(Status::DataLoss("truncated GLB chunk header"));
    const std::uint64_t chunk = ReadU32(glb.data() + at);
    const std::uint32_t type = ReadU32(glb.data() + at + 4);
    if (chunk > length - at - 8) return Unexpected(Status::DataLoss("truncated GLB chunk"));
    const std::uint8_t* data = glb.data() + at + 8;
    if (!have_json) {
      if (type != kChunkJson) {
        return Unexpected(Status::InvalidArgument("the first GLB chunk is not JSON", "glb"));
      }
      c.json_text.assign(reinterpret_cast<const char*>(data), chunk);
      have_json = true;
    } else if (type == kChunkBin && !c.bin && c.rest.empty()) {
      c.bin.emplace(data, data + chunk);
    } else {
      c.rest.insert(c.rest.end(), glb.data() + at, data + chunk);
    }
    at += 8 + chunk;
  }
  if (!have_json) return Unexpected(Status::InvalidArgument("the GLB has no JSON chunk", "glb"));
  return c;
}

// An array member of `object`, created empty when absent; InvalidArgument when it is not one.
Result<Json*> ArrayMember(Json& object, const char* key) {
  if (!object.contains(key)) object[key] = Json::array();
  Json& a = object[key];
  if (!a.is_array()) {
    return Unexpected(Status::InvalidArgument(std::string(key) + " is not an array", key));
  }
  return &a;
}

// The nodes that instance meshes[mesh].
std::vector<int> MeshNodes(const Json& doc, int mesh) {
  std::vector<int> out;
  const auto nodes = doc.find("nodes");
  if (nodes == doc.end() || !nodes->is_array()) return out;
  for (std::size_t i = 0; i < nodes->size(); ++i) {
    const Json& n = (*nodes)[i];
    if (!n.is_object()) continue;
    const auto m = n.find("mesh");
    if (m != n.end() && m->is_number_integer() && m->get<std::int64_t>() == mesh) {
      out.push_back(static_cast<int>(i));
    }
  }
  return out;
}

// Every primitive of meshes[mesh] has exactly `targets` morph targets.
Status CheckMesh(const Json& doc, int mesh, std::size_t targets) {
  const auto meshes = doc.find("meshes");
  if (mesh < 0 || meshes == doc.end() || !meshes->is_array() ||
      static_cast<std::size_t>(mesh) >= meshes->size()) {
    return Status::InvalidArgument("the GLB has no mesh " + std::to_string(mesh), "mesh");
  }
  const Json& m = (*meshes)[static_cast<std::size_t>(mesh)];
  const auto prims = m.is_object() ? m.find("primitives") : m.end();
  if (!m.is_object() || prims == m.end() || !prims->is_array() || prims->empty()) {
    return Status::InvalidArgument("mesh " + std::to_string(mesh) + " has no primitives", "mesh");
  }
  for (std::size_t p = 0; p < prims->size(); ++p) {
    const Json& prim = (*prims)[p];
    const auto t = prim.is_object() ? prim.find("targets") : prim.end();
    const std::size_t n = (t != prim.end() && t->is_array()) ? t->size() : 0;
    if (n != targets) {
      return Status::InvalidArgument("mesh " + std::to_string(mesh) + " primitive " +
                                         std::to_string(p) + " has " + std::to_string(n) +
                                         " morph targets, the rig " + std::to_string(targets),
                                     "mesh");
    }
  }
  return Status::Ok();
}

// The clip's weights for all targets, frame-major (glTF's weights sampler output layout).
Result<std::vector<float>> TargetWeights(const Clip& clip,
                                         const std::unordered_map<std::string, std::size_t>& index,
                                         std::size_t targets) {
  const std::size_t frames = clip.times.size();
  if (clip.curves.size() != clip.shapes.size()) {
    return Unexpected(Status::InvalidArgument("clip shapes and curves differ in number", "clip"));
  }
  std::vector<float> out(frames * targets, 0.0f);
  for (std::size_t s = 0; s < clip.shapes.size(); ++s) {
    const auto it = index.find(clip.shapes[s]);
    if (it == index.end()) {
      return Unexpected(Status::InvalidArgument(
          "clip shape '" + clip.shapes[s] + "' is not a morph target of the mesh", "clip"));
    }
    if (clip.curves[s].size() != frames) {
      return Unexpected(Status::InvalidArgument(
          "the curve of '" + clip.shapes[s] + "' does not have one value per time", "clip"));
    }
    for (std::size_t k = 0; k < frames; ++k) {
      out[k * targets + it->second] = static_cast<float>(clip.curves[s][k]);
    }
  }
  return out;
}

// Appends `values` to the binary data as a new buffer view + SCALAR float accessor of
// `count` elements; returns the accessor's index.
std::size_t AppendAccessor(Json& views, Json& accessors, std::vector<std::uint8_t>* bin,
                           std::span<const float> values, std::optional<float> min,
                           std::optional<float> max) {
  const std::size_t offset = bin->size();  // kept 4-aligned: only floats are appended
  const std::size_t bytes = values.size() * sizeof(float);
  bin->resize(offset + bytes);
  if (bytes > 0) std::memcpy(bin->data() + offset, values.data(), bytes);
  views.push_back({{"buffer", 0}, {"byteOffset", offset}, {"byteLength", bytes}});
  Json accessor = {{"bufferView", views.size() - 1},
                   {"componentType", kFloat},
                   {"count", values.size()},
                   {"type", "SCALAR"}};
  if (min) accessor["min"] = Json::array({*min});
  if (max) accessor["max"] = Json::array({*max});
  accessors.push_back(std::move(accessor));
  return accessors.size() - 1;
}

std::vector<std::uint8_t> AssembleGlb(const std::string& json_text,
                                      const std::vector<std::uint8_t>& bin,
                                      const std::vector<std::uint8_t>& rest) {
  const std::size_t json_len = Align4(json_text.size());
  const std::size_t bin_len = Align4(bin.size());
  std::vector<std::uint8_t> out;
  out.reserve(12 + 8 + json_len + 8 + bin_len + rest.size());
  AppendU32(&out, kGlbMagic);
  AppendU32(&out, 2);
  AppendU32(&out, static_cast<std::uint32_t>(12 + 8 + json_len + 8 + bin_len + rest.size()));
  AppendU32(&out, static_cast<std::uint32_t>(json_len));
  AppendU32(&out, kChunkJson);
  out.insert(out.end(), json_text.begin(), json_text.end());
  out.resize(out.size() + json_len - json_text.size(), ' ');
  AppendU32(&out, static_cast<std::uint32_t>(bin_len));
  AppendU32(&out, kChunkBin);
  out.insert(out.end(), bin.begin(), bin.end());
  out.resize(out.size() + bin_len - bin.size(), 0);
  out.insert(out.end(), rest.begin(), rest.end());
  return out;
}

}  // namespace

Result<std::vector<std::uint8_t>> AppendMorphAnimations(std::span<const std::uint8_t> glb, int mesh,
                                                        std::span<const std::string> target_names,
                                                        std::span<const NamedClip> clips) {
  auto container = SplitGlb(glb);
  if (!container) return Unexpected(container.error());
  Json doc = Json::parse(container->json_text, nullptr, /*allow_exceptions=*/false);
  if (!doc.is_object()) {
    return Unexpected(Status::InvalidArgument("the GLB's JSON chunk is not a JSON object", "glb"));
  }
  if (Status s = CheckMesh(doc, mesh, target_names.size()); !s.ok()) return Unexpected(s);
  const std::vector<int> nodes = MeshNodes(doc, mesh);
  if (nodes.empty()) {
    return Unexpected(Status::FailedPrecondition("no node instances mesh " + std::to_string(mesh) +
                                                 ": there is nothing to animate"));
  }
  std::unordered_map<std::string, std::size_t> index;
  for (std::size_t i = 0; i < target_names.size(); ++i) index.emplace(target_names[i], i);

  auto buffers = ArrayMember(doc, "buffers");
  auto views = ArrayMember(doc, "bufferViews");
  auto accessors = ArrayMember(doc, "accessors");
  auto animations = ArrayMember(doc, "animations");
  for (const auto* r : {&buffers, &views, &accessors, &animations}) {
    if (!*r) return Unexpected(r->error());
  }
  std::vector<std::uint8_t> bin;
  if (container->bin) {
    if ((*buffers)->empty() || !(**buffers)[0].is_object() || (**buffers)[0].contains("uri")) {
      return Unexpected(Status::InvalidArgument(
          "the GLB has a binary chunk but buffers[0] does not address it", "glb"));
    }
    bin = std::move(*container->bin);
  } else if ((*buffers)->empty()) {
    (*buffers)->push_back(Json::object());
  } else {
    return Unexpected(Status::Unimplemented(
        "buffers[0] is an external file: there is no binary chunk to append to", "glb"));
  }
  bin.resize(Align4(bin.size()), 0);

  // Animation names stay unique: a clip whose name the asset (or an earlier clip) has
  // already is named "<name> (2)", "<name> (3)"...
  std::unordered_set<std::string> taken;
  for (const Json& a : **animations) {
    if (a.is_object() && a.contains("name") && a["name"].is_string()) {
      taken.insert(a["name"].get<std::string>());
    }
  }
  for (const NamedClip& named : clips) {
    std::string name = named.name;
    for (int k = 2; taken.contains(name); ++k) name = named.name + " (" + std::to_string(k) + ")";
    taken.insert(name);
    const Clip& clip = named.clip;
    auto weights = TargetWeights(clip, index, target_names.size());
    if (!weights) return Unexpected(weights.error());
    std::vector<float> times(clip.times.begin(), clip.times.end());
    std::optional<float> t_min, t_max;
    if (!times.empty()) t_min = times.front(), t_max = times.back();
    const std::size_t input = AppendAccessor(**views, **accessors, &bin, times, t_min, t_max);
    const std::size_t output =
        AppendAccessor(**views, **accessors, &bin, *weights, std::nullopt, std::nullopt);
    Json channels = Json::array();
    for (int node : nodes) {
      channels.push_back({{"sampler", 0}, {"target", {{"node", node}, {"path", "weights"}}}});
    }
    (*animations)
        ->push_back(
            {{"name", std::move(name)},
             {"samplers",
              Json::array({{{"input", input}, {"output", output}, {"interpolation", "LINEAR"}}})},
             {"channels", std::move(channels)}});
  }
  (**buffers)[0]["byteLength"] = bin.size();

  std::string text;
  try {
    text = doc.dump();
  } catch (const Json::exception&) {
    return Unexpected(Status::InvalidArgument("the GLB's JSON holds invalid UTF-8", "glb"));
  }
  const std::uint64_t total =
      12 + 8 + Align4(text.size()) + 8 + Align4(bin.size()) + container->rest.size();
  if (total > kMaxGlbBytes) {
    return Unexpected(Status::OutOfRange("the animated GLB would exceed 4 GiB", "count"));
  }
  return AssembleGlb(text, bin, container->rest);
}

}  // namespace smiled
