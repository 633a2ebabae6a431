// glTF 2.0 binary rig import (DESIGN §5 "Rig formats", §6 landmarks).
//
// Reads the GLB container and the few glTF objects a rig needs (nodes, meshes, accessors,
// bufferViews, buffers) with nlohmann-json, decodes EXT_meshopt_compression buffer views
// with meshoptimizer and dequantises KHR_mesh_quantization accessors. Every length, index
// and count from the file is checked before it is used: the input may be hostile.
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>
#include <optional>
#include <string>
#include <unordered_set>

#include <meshoptimizer.h>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "smiled/rig_io.h"

namespace smiled {
namespace {

using Json = nlohmann::json;

constexpr std::uint32_t kGlbMagic = 0x46546C67;  // "glTF"
constexpr std::uint32_t kChunkJson = 0x4E4F534A;
constexpr std::uint32_t kChunkBin = 0x004E4942;

constexpr int kByte = 5120, kUnsignedByte = 5121, kShort = 5122, kUnsignedShort = 5123,
              kUnsignedInt = 5125, kFloat = 5126;

std::uint32_t ReadU32(const std::uint8_t* p) {
  std::uint32_t v;
  std::memcpy(&v, p, 4);
  return v;  // GLB is little-endian; so are the targets we build for.
}

Status DataLossAt(std::string message, std::string field = {}) {
  return Status(StatusCode::kDataLoss, std::move(message), std::move(field));
}

std::string Field(std::string_view array, std::size_t index) {
  return std::string(array) + "[" + std::to_string(index) + "]";
}

// Extensions that only affect textures/materials/lights: geometry does not depend on them.
bool IsGeometryNeutralExtension(std::string_view name) {
  static constexpr std::string_view kNeutral[] = {"KHR_texture_basisu",  "KHR_texture_transform",
                                                  "EXT_texture_webp",    "EXT_texture_avif",
                                                  "KHR_lights_punctual", "KHR_materials_variants"};
  for (std::string_view n : kNeutral) {
    if (name == n) return true;
  }
  return name.starts_with("KHR_materials_");
}

bool IsSupportedExtension(std::string_view name) {
  return name == "EXT_meshopt_compression" || name == "KHR_mesh_quantization";
}

// Non-negative integer property (glTF integers); `fallback` when absent (or error when
// `fallback` is empty).
Status GetIndex(const Json& object, const char* key, const std::string& field,
                std::optional<std::uint64_t> fallback, std::uint64_t* out) {
  const auto it = object.find(key);
  if (it == object.end()) {
    if (!fallback) return Status::InvalidArgument("is required", field + "." + key);
    *out = *fallback;
    return Status::Ok();
  }
  if (it->is_number_unsigned()) {
    *out = it->get<std::uint64_t>();
  } else if (it->is_number_integer() && it->get<std::int64_t>() >= 0) {
    *out = static_cast<std::uint64_t>(it->get<std::int64_t>());
  } else {
    return Status::InvalidArgument("must be a non-negative integer", field + "." + key);
  }
  if (*out > (std::uint64_t{1} << 53)) {
    return Status::InvalidArgument("is too large", field + "." + key);
  }
  return Status::Ok();
}

Status GetNumbers(const Json& value, std::size_t n, const std::string& field, double* out) {
  if (!value.is_array() || value.size() != n) {
    return Status::InvalidArgument("must be an array of " + std::to_string(n) + " numbers", field);
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (!value[i].is_number()) {
      return Status::InvalidArgument("must be an array of " + std::to_string(n) + " numbers",
                                     field);
    }
    out[i] = value[i].get<double>();
    if (!std::isfinite(out[i])) return Status::InvalidArgument("must be finite", field);
  }
  return Status::Ok();
}

struct Accessor {
  std::string field;
  int component_type = kFloat;
  std::size_t component_size = 4;
  int num_components = 3;
  bool normalized = false;
  std::uint64_t count = 0;
  std::span<const std::uint8_t> data;  // starts at the first element; empty if no bufferView
  std::uint64_t stride = 0;
  // Sparse substitution: indices and tightly packed values.
  std::uint64_t sparse_count = 0;
  std::span<const std::uint8_t> sparse_indices;
  std::size_t sparse_index_size = 0;
  std::span<const std::uint8_t> sparse_values;
};

std::size_t ComponentSize(int type) {
  switch (type) {
    case kByte:
    case kUnsignedByte:
      return 1;
    case kShort:
    case kUnsignedShort:
      return 2;
    case kUnsignedInt:
    case kFloat:
      return 4;
    default:
      return 0;
  }
}

// One component, dequantised per KHR_mesh_quantization (normalized integers map to [−1, 1]
// or [0, 1] as in glTF 2.0 §3.11; non-normalized integers are their value).
// A little-endian T at p (glTF buffers are little-endian, as is every target we build for).
template <class T>
T Load(const std::uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

double DecodeComponent(const std::uint8_t* p, int type, bool normalized) {
  switch (type) {
    case kByte:
      return normalized ? std::max(Load<std::int8_t>(p) / 127.0, -1.0) : Load<std::int8_t>(p);
    case kUnsignedByte:
      return normalized ? Load<std::uint8_t>(p) / 255.0 : Load<std::uint8_t>(p);
    case kShort:
      return normalized ? std::max(Load<std::int16_t>(p) / 32767.0, -1.0) : Load<std::int16_t>(p);
    case kUnsignedShort:
      return normalized ? Load<std::uint16_t>(p) / 65535.0 : Load<std::uint16_t>(p);
    case kUnsignedInt:
      return normalized ? Load<std::uint32_t>(p) / 4294967295.0 : Load<std::uint32_t>(p);
    default:
      return Load<float>(p);
  }
}

std::uint64_t ReadIndexValue(const std::uint8_t* p, std::size_t size) {
  if (size == 1) return *p;
  if (size == 2) return Load<std::uint16_t>(p);
  return Load<std::uint32_t>(p);
}

struct Node {
  std::string name;
  int mesh = -1;
  int parent = -1;
  Eigen::Matrix4d local = Eigen::Matrix4d::Identity();
};

// The parsed GLB with lazily decoded buffer views.
class GltfFile {
 public:
  Status Open(std::span<const std::uint8_t> bytes, const GltfLoadOptions& options);
  Status CheckExtensions() const;
  Status ReadNodes();
  Result<Accessor> GetAccessor(std::uint64_t index);
  Result<Eigen::Vector3d> ReadVec3(const Accessor& a, std::uint64_t element) const;
  Result<Eigen::Matrix4d> NodeWorld(int node) const;
  Result<int> MeshNode(int mesh, int requested_node) const;
  Result<int> NodeByName(std::string_view name, const std::string& field) const;
  Result<const Json*> Object(const char* array, std::uint64_t index) const;
  const Json& doc() const { return doc_; }

 private:
  Result<std::span<const std::uint8_t>> BufferData(std::uint64_t index) const;
  Result<std::span<const std::uint8_t>> ViewData(std::uint64_t index, std::uint64_t* stride);
  Result<std::span<const std::uint8_t>> DecodeMeshopt(std::uint64_t view_index, const Json& view,
                                                      const Json& ext);

  GltfLoadOptions options_;
  Json doc_;
  std::span<const std::uint8_t> bin_;
  bool has_bin_ = false;
  std::vector<std::optional<std::vector<std::uint8_t>>> decoded_;
  std::size_t decoded_bytes_ = 0;
  std::vector<Node> nodes_;
};

Status GltfFile::Open(std::span<const std::uint8_t> bytes, const GltfLoadOptions& options) {
  options_ = options;
  if (bytes.size() < 4 || ReadU32(bytes.data()) != kGlbMagic) {
    return Status::InvalidArgument("not a glTF binary (GLB): the 'glTF' magic is missing");
  }
  if (bytes.size() < 12) return DataLossAt("truncated GLB: the 12-byte header is incomplete");
  const std::uint32_t version = ReadU32(bytes.data() + 4);
  if (version != 2) {
    return Status::Unimplemented("GLB container version " + std::to_string(version) +
                                 " (only version 2 is supported)");
  }
  const std::uint32_t length = ReadU32(bytes.data() + 8);
  if (length > bytes.size()) {
    return DataLossAt("truncated GLB: the header declares " + std::to_string(length) +
                      " bytes but there are " + std::to_string(bytes.size()));
  }
  if (length < 20) return DataLossAt("the GLB header declares a length without a JSON chunk");
  std::size_t offset = 12;
  bool have_json = false;
  std::span<const std::uint8_t> json;
  int chunk = 0;
  while (offset < length) {
    if (length - offset < 8) return DataLossAt("truncated GLB chunk header");
    const std::uint32_t chunk_length = ReadU32(bytes.data() + offset);
    const std::uint32_t chunk_type = ReadU32(bytes.data() + offset + 4);
    offset += 8;
    if (chunk_length > length - offset) {
      return DataLossAt("GLB chunk " + std::to_string(chunk) + " declares " +
                        std::to_string(chunk_length) + " bytes past the end of the file");
    }
    const std::span<const std::uint8_t> data = bytes.subspan(offset, chunk_length);
    if (chunk == 0) {
      if (chunk_type != kChunkJson) return DataLossAt("the first GLB chunk is not JSON");
      json = data;
      have_json = true;
    } else if (chunk == 1 && chunk_type == kChunkBin) {
      bin_ = data;
      has_bin_ = true;
    } else if (chunk_type == kChunkJson || chunk_type == kChunkBin) {
      return DataLossAt("unexpected extra GLB chunk of type JSON or BIN");
    }  // Other chunk types are skipped, as the spec requires.
    offset += chunk_length;
    ++chunk;
  }
  if (!have_json) return DataLossAt("the GLB has no JSON chunk");
  doc_ = Json::parse(json.begin(), json.end(), nullptr, /*allow_exceptions=*/false);
  if (doc_.is_discarded()) return Status::InvalidArgument("the GLB JSON chunk is not valid JSON");
  if (!doc_.is_object()) return Status::InvalidArgument("the glTF JSON must be an object");
  if (const auto asset = doc_.find("asset"); asset != doc_.end()) {
    if (asset->is_object()) {
      const auto v = asset->find("version");
      if (v != asset->end() && v->is_string() && !v->get<std::string>().starts_with("2.")) {
        return Status::Unimplemented(
            "glTF version " + v->get<std::string>() + " (only 2.x is supported)", "asset.version");
      }
    }
  }
  for (const char* array : {"nodes", "meshes", "accessors", "bufferViews", "buffers"}) {
    const auto it = doc_.find(array);
    if (it == doc_.end()) continue;
    if (!it->is_array()) return Status::InvalidArgument("must be an array", array);
    if (it->size() > options_.max_objects)
      return Status::InvalidArgument("too many objects", array);
  }
  if (const auto views = doc_.find("bufferViews"); views != doc_.end()) {
    decoded_.resize(views->size());
  }
  return Status::Ok();
}

Status GltfFile::CheckExtensions() const {
  const auto required = doc_.find("extensionsRequired");
  if (required == doc_.end()) return Status::Ok();
  if (!required->is_array())
    return Status::InvalidArgument("must be an array", "extensionsRequired");
  std::string unsupported;
  for (const Json& name : *required) {
    if (!name.is_string()) {
      return Status::InvalidArgument("must be an array of strings", "extensionsRequired");
    }
    const std::string n = name.get<std::string>();
    if (IsSupportedExtension(n) || IsGeometryNeutralExtension(n)) continue;
    if (!unsupported.empty()) unsupported += ", ";
    unsupported += n;
  }
  if (!unsupported.empty()) {
    return Status::Unimplemented(
        "the file requires glTF extensions the rig importer does not "
        "support: " +
            unsupported +
            " (supported: "
            "EXT_meshopt_compression, KHR_mesh_quantization; texture-only "
            "extensions are ignored)",
        "extensionsRequired");
  }
  return Status::Ok();
}

Result<const Json*> GltfFile::Object(const char* array, std::uint64_t index) const {
  const auto it = doc_.find(array);
  if (it == doc_.end() || !it->is_array() || index >= it->size()) {
    return Unexpected(Status::InvalidArgument(
        "index " + std::to_string(index) + " is out of range (" +
            std::to_string(it == doc_.end() || !it->is_array() ? 0 : it->size()) + " " + array +
            ")",
        Field(array, index)));
  }
  const Json& object = (*it)[static_cast<std::size_t>(index)];
  if (!object.is_object()) {
    return Unexpected(Status::InvalidArgument("must be an object", Field(array, index)));
  }
  return &object;
}

Result<std::span<const std::uint8_t>> GltfFile::BufferData(std::uint64_t index) const {
  Result<const Json*> buffer = Object("buffers", index);
  if (!buffer) return Unexpected(buffer.error());
  const std::string field = Field("buffers", index);
  std::uint64_t byte_length = 0;
  if (Status s = GetIndex(**buffer, "byteLength", field, std::nullopt, &byte_length); !s.ok()) {
    return Unexpected(s);
  }
  if ((*buffer)->contains("uri")) {
    return Unexpected(Status::Unimplemented(
        "buffers with a uri (external or data: URIs) are not supported in a GLB rig", field));
  }
  if (index == 0 && has_bin_) {
    if (byte_length > bin_.size()) {
      return Unexpected(DataLossAt("byteLength " + std::to_string(byte_length) +
                                       " exceeds the GLB BIN chunk (" +
                                       std::to_string(bin_.size()) + " bytes)",
                                   field));
    }
    return bin_.first(static_cast<std::size_t>(byte_length));
  }
  const auto ext = (*buffer)->find("extensions");
  if (ext != (*buffer)->end() && ext->is_object() && ext->contains("EXT_meshopt_compression")) {
    return Unexpected(Status::InvalidArgument(
        "is an EXT_meshopt_compression fallback buffer without data, read by an uncompressed "
        "buffer view",
        field));
  }
  return Unexpected(
      Status::InvalidArgument("has no data (no uri and not the GLB BIN chunk)", field));
}

Result<std::span<const std::uint8_t>> GltfFile::DecodeMeshopt(std::uint64_t view_index,
                                                              const Json& view, const Json& ext) {
  const std::string field =
      Field("bufferViews", view_index) + ".extensions.EXT_meshopt_compression";
  if (!ext.is_object()) return Unexpected(Status::InvalidArgument("must be an object", field));
  std::uint64_t buffer = 0, offset = 0, length = 0, stride = 0, count = 0, view_length = 0;
  for (auto [key, out, fallback] :
       {std::tuple{"buffer", &buffer, std::optional<std::uint64_t>()},
        std::tuple{"byteOffset", &offset, std::optional<std::uint64_t>(0)},
        std::tuple{"byteLength", &length, std::optional<std::uint64_t>()},
        std::tuple{"byteStride", &stride, std::optional<std::uint64_t>()},
        std::tuple{"count", &count, std::optional<std::uint64_t>()}}) {
    if (Status s = GetIndex(ext, key, field, fallback, out); !s.ok()) return Unexpected(s);
  }
  if (Status s = GetIndex(view, "byteLength", Field("bufferViews", view_index), std::nullopt,
                          &view_length);
      !s.ok()) {
    return Unexpected(s);
  }
  const auto mode_it = ext.find("mode");
  if (mode_it == ext.end() || !mode_it->is_string()) {
    return Unexpected(Status::InvalidArgument("must be a string", field + ".mode"));
  }
  const std::string mode = mode_it->get<std::string>();
  std::string filter = "NONE";
  if (const auto f = ext.find("filter"); f != ext.end()) {
    if (!f->is_string())
      return Unexpected(Status::InvalidArgument("must be a string", field + ".filter"));
    filter = f->get<std::string>();
  }
  Result<std::span<const std::uint8_t>> source = BufferData(buffer);
  if (!source) return Unexpected(source.error().WithFieldPrefix(field));
  if (offset > source->size() || length > source->size() - offset) {
    return Unexpected(DataLossAt("the compressed range lies outside its buffer", field));
  }
  if (stride == 0 || stride > 256) {
    return Unexpected(Status::InvalidArgument("must be in 1..256", field + ".byteStride"));
  }
  if (count > view_length / stride) {
    return Unexpected(Status::InvalidArgument(
        "count × byteStride exceeds the buffer view's byteLength", field + ".count"));
  }
  const std::uint64_t decoded_length = count * stride;
  if (decoded_length >
      options_.max_decoded_bytes - std::min(decoded_bytes_, options_.max_decoded_bytes)) {
    return Unexpected(Status::ResourceExhausted("decoded meshopt data exceed the " +
                                                std::to_string(options_.max_decoded_bytes) +
                                                "-byte limit"));
  }
  const std::span<const std::uint8_t> src =
      source->subspan(static_cast<std::size_t>(offset), static_cast<std::size_t>(length));
  // The decoded view holds count × byteStride bytes (<= its byteLength, checked above).
  std::vector<std::uint8_t> out(static_cast<std::size_t>(decoded_length), 0);
  const auto n = static_cast<std::size_t>(count);
  const auto s = static_cast<std::size_t>(stride);
  int rc = 0;
  if (mode == "ATTRIBUTES") {
    if (s % 4 != 0) {
      return Unexpected(
          Status::InvalidArgument("must be a multiple of 4 for ATTRIBUTES", field + ".byteStride"));
    }
    rc = meshopt_decodeVertexBuffer(out.data(), n, s, src.data(), src.size());
    if (rc == 0 && filter != "NONE") {
      if (filter == "OCTAHEDRAL") {
        if (s != 4 && s != 8) {
          return Unexpected(Status::InvalidArgument("must be 4 or 8 for the OCTAHEDRAL filter",
                                                    field + ".byteStride"));
        }
        meshopt_decodeFilterOct(out.data(), n, s);
      } else if (filter == "QUATERNION") {
        if (s != 8) {
          return Unexpected(Status::InvalidArgument("must be 8 for the QUATERNION filter",
                                                    field + ".byteStride"));
        }
        meshopt_decodeFilterQuat(out.data(), n, s);
      } else if (filter == "EXPONENTIAL") {
        meshopt_decodeFilterExp(out.data(), n, s);
      } else {
        return Unexpected(
            Status::Unimplemented("unknown meshopt filter '" + filter + "'", field + ".filter"));
      }
    }
  } else if (mode == "TRIANGLES" || mode == "INDICES") {
    if (s != 2 && s != 4) {
      return Unexpected(
          Status::InvalidArgument("must be 2 or 4 for index data", field + ".byteStride"));
    }
    if (filter != "NONE") {
      return Unexpected(Status::InvalidArgument("index data take no filter", field + ".filter"));
    }
    if (mode == "TRIANGLES") {
      if (n % 3 != 0) {
        return Unexpected(
            Status::InvalidArgument("must be a multiple of 3 for TRIANGLES", field + ".count"));
      }
      rc = meshopt_decodeIndexBuffer(out.data(), n, s, src.data(), src.size());
    } else {
      rc = meshopt_decodeIndexSequence(out.data(), n, s, src.data(), src.size());
    }
  } else {
    return Unexpected(
        Status::Unimplemented("unknown meshopt mode '" + mode + "'", field + ".mode"));
  }
  if (rc != 0) {
    return Unexpected(
        DataLossAt("meshopt data failed to decode (error " + std::to_string(rc) + ")", field));
  }
  decoded_bytes_ += out.size();
  auto& slot = decoded_[static_cast<std::size_t>(view_index)];
  slot = std::move(out);
  return std::span<const std::uint8_t>(*slot);
}

Result<std::span<const std::uint8_t>> GltfFile::ViewData(std::uint64_t index,
                                                         std::uint64_t* stride) {
  Result<const Json*> view = Object("bufferViews", index);
  if (!view) return Unexpected(view.error());
  const std::string field = Field("bufferViews", index);
  *stride = 0;
  if (Status s = GetIndex(**view, "byteStride", field, 0, stride); !s.ok()) return Unexpected(s);
  if (*stride != 0 && (*stride < 4 || *stride > 252)) {
    return Unexpected(Status::InvalidArgument("must be in 4..252", field + ".byteStride"));
  }
  if (const auto ext = (*view)->find("extensions"); ext != (*view)->end() && ext->is_object()) {
    if (const auto meshopt = ext->find("EXT_meshopt_compression"); meshopt != ext->end()) {
      auto& slot = decoded_[static_cast<std::size_t>(index)];
      if (slot.has_value()) return std::span<const std::uint8_t>(*slot);
      return DecodeMeshopt(index, **view, *meshopt);
    }
  }
  std::uint64_t buffer = 0, offset = 0, length = 0;
  if (Status s = GetIndex(**view, "buffer", field, std::nullopt, &buffer); !s.ok())
    return Unexpected(s);
  if (Status s = GetIndex(**view, "byteOffset", field, 0, &offset); !s.ok()) return Unexpected(s);
  if (Status s = GetIndex(**view, "byteLength", field, std::nullopt, &length); !s.ok()) {
    return Unexpected(s);
  }
  Result<std::span<const std::uint8_t>> data = BufferData(buffer);
  if (!data) return Unexpected(data.error().WithFieldPrefix(field));
  if (offset > data->size() || length > data->size() - offset) {
    return Unexpected(DataLossAt("the buffer view lies outside its buffer", field));
  }
  return data->subspan(static_cast<std::size_t>(offset), static_cast<std::size_t>(length));
}

Result<Accessor> GltfFile::GetAccessor(std::uint64_t index) {
  Result<const Json*> object = Object("accessors", index);
  if (!object) return Unexpected(object.error());
  const Json& a = **object;
  Accessor out;
  out.field = Field("accessors", index);
  std::uint64_t component_type = 0, offset = 0;
  if (Status s = GetIndex(a, "componentType", out.field, std::nullopt, &component_type); !s.ok()) {
    return Unexpected(s);
  }
  out.component_type = static_cast<int>(std::min<std::uint64_t>(component_type, 1u << 30));
  out.component_size = ComponentSize(out.component_type);
  if (out.component_size == 0) {
    return Unexpected(
        Status::InvalidArgument("is not a glTF component type", out.field + ".componentType"));
  }
  if (Status s = GetIndex(a, "count", out.field, std::nullopt, &out.count); !s.ok()) {
    return Unexpected(s);
  }
  if (out.count == 0 || out.count > 0xFFFFFFFFu) {
    return Unexpected(Status::InvalidArgument("must be in 1..2^32-1", out.field + ".count"));
  }
  const auto type = a.find("type");
  if (type == a.end() || !type->is_string()) {
    return Unexpected(Status::InvalidArgument("must be a string", out.field + ".type"));
  }
  const std::string t = type->get<std::string>();
  if (t == "SCALAR") {
    out.num_components = 1;
  } else if (t == "VEC2") {
    out.num_components = 2;
  } else if (t == "VEC3") {
    out.num_components = 3;
  } else if (t == "VEC4" || t == "MAT2") {
    out.num_components = 4;
  } else {
    return Unexpected(
        Status::Unimplemented("accessor type '" + t + "' is not read", out.field + ".type"));
  }
  if (const auto n = a.find("normalized"); n != a.end()) {
    if (!n->is_boolean())
      return Unexpected(Status::InvalidArgument("must be a boolean", out.field + ".normalized"));
    out.normalized = n->get<bool>();
  }
  if (Status s = GetIndex(a, "byteOffset", out.field, 0, &offset); !s.ok()) return Unexpected(s);
  const std::uint64_t element_size =
      out.component_size * static_cast<std::uint64_t>(out.num_components);
  if (a.contains("bufferView")) {
    std::uint64_t view = 0;
    if (Status s = GetIndex(a, "bufferView", out.field, std::nullopt, &view); !s.ok())
      return Unexpected(s);
    std::uint64_t stride = 0;
    Result<std::span<const std::uint8_t>> data = ViewData(view, &stride);
    if (!data) return Unexpected(data.error());
    out.stride = stride == 0 ? element_size : stride;
    if (out.stride < element_size) {
      return Unexpected(
          Status::InvalidArgument("byteStride is smaller than an element", out.field));
    }
    // Last element end = offset + stride·(count − 1) + element_size; all terms < 2^53·2^8.
    if (offset > data->size() || (out.count - 1) > (data->size() - offset) / out.stride ||
        (out.count - 1) * out.stride + element_size > data->size() - offset) {
      return Unexpected(Status::InvalidArgument(
          "count × stride exceeds its buffer view (" + std::to_string(data->size()) + " bytes)",
          out.field + ".count"));
    }
    out.data = data->subspan(static_cast<std::size_t>(offset));
  }
  if (const auto sparse = a.find("sparse"); sparse != a.end()) {
    const std::string sf = out.field + ".sparse";
    if (!sparse->is_object()) return Unexpected(Status::InvalidArgument("must be an object", sf));
    if (Status s = GetIndex(*sparse, "count", sf, std::nullopt, &out.sparse_count); !s.ok()) {
      return Unexpected(s);
    }
    if (out.sparse_count == 0 || out.sparse_count > out.count) {
      return Unexpected(Status::InvalidArgument("must be in 1..accessor count", sf + ".count"));
    }
    const auto indices = sparse->find("indices");
    const auto values = sparse->find("values");
    if (indices == sparse->end() || !indices->is_object() || values == sparse->end() ||
        !values->is_object()) {
      return Unexpected(Status::InvalidArgument("needs objects 'indices' and 'values'", sf));
    }
    std::uint64_t iview = 0, ioffset = 0, itype = 0, vview = 0, voffset = 0, unused = 0;
    if (Status s = GetIndex(*indices, "bufferView", sf + ".indices", std::nullopt, &iview); !s.ok())
      return Unexpected(s);
    if (Status s = GetIndex(*indices, "byteOffset", sf + ".indices", 0, &ioffset); !s.ok())
      return Unexpected(s);
    if (Status s = GetIndex(*indices, "componentType", sf + ".indices", std::nullopt, &itype);
        !s.ok())
      return Unexpected(s);
    if (Status s = GetIndex(*values, "bufferView", sf + ".values", std::nullopt, &vview); !s.ok())
      return Unexpected(s);
    if (Status s = GetIndex(*values, "byteOffset", sf + ".values", 0, &voffset); !s.ok())
      return Unexpected(s);
    if (itype != kUnsignedByte && itype != kUnsignedShort && itype != kUnsignedInt) {
      return Unexpected(Status::InvalidArgument("must be an unsigned integer type",
                                                sf + ".indices.componentType"));
    }
    out.sparse_index_size = ComponentSize(static_cast<int>(itype));
    Result<std::span<const std::uint8_t>> idata = ViewData(iview, &unused);
    if (!idata) return Unexpected(idata.error());
    Result<std::span<const std::uint8_t>> vdata = ViewData(vview, &unused);
    if (!vdata) return Unexpected(vdata.error());
    const std::uint64_t ibytes = out.sparse_count * out.sparse_index_size;
    const std::uint64_t vbytes = out.sparse_count * element_size;
    if (ioffset > idata->size() || ibytes > idata->size() - ioffset || voffset > vdata->size() ||
        vbytes > vdata->size() - voffset) {
      return Unexpected(Status::InvalidArgument("sparse data exceed their buffer views", sf));
    }
    out.sparse_indices =
        idata->subspan(static_cast<std::size_t>(ioffset), static_cast<std::size_t>(ibytes));
    out.sparse_values =
        vdata->subspan(static_cast<std::size_t>(voffset), static_cast<std::size_t>(vbytes));
    for (std::uint64_t i = 0; i < out.sparse_count; ++i) {
      if (ReadIndexValue(out.sparse_indices.data() + i * out.sparse_index_size,
                         out.sparse_index_size) >= out.count) {
        return Unexpected(
            Status::InvalidArgument("a sparse index is out of range", sf + ".indices"));
      }
    }
  }
  return out;
}

Result<Eigen::Vector3d> GltfFile::ReadVec3(const Accessor& a, std::uint64_t element) const {
  if (a.num_components != 3) {
    return Unexpected(Status::InvalidArgument("must be a VEC3 accessor", a.field + ".type"));
  }
  if (element >= a.count) {
    return Unexpected(Status::InvalidArgument("element out of range", a.field));
  }
  const std::uint8_t* p = nullptr;
  // Sparse values override the base (the last match wins, as for repeated indices).
  for (std::uint64_t i = a.sparse_count; i-- > 0;) {
    if (ReadIndexValue(a.sparse_indices.data() + i * a.sparse_index_size, a.sparse_index_size) ==
        element) {
      p = a.sparse_values.data() + i * a.component_size * 3;
      break;
    }
  }
  if (p == nullptr && !a.data.empty()) p = a.data.data() + element * a.stride;
  Eigen::Vector3d v = Eigen::Vector3d::Zero();
  if (p != nullptr) {
    for (int c = 0; c < 3; ++c) {
      v(c) = DecodeComponent(p + static_cast<std::size_t>(c) * a.component_size, a.component_type,
                             a.normalized);
    }
  }
  if (!v.allFinite()) {
    return Unexpected(
        Status::InvalidArgument("element " + std::to_string(element) + " is not finite", a.field));
  }
  return v;
}

Status GltfFile::ReadNodes() {
  const auto nodes = doc_.find("nodes");
  if (nodes == doc_.end()) return Status::Ok();
  nodes_.resize(nodes->size());
  for (std::size_t i = 0; i < nodes->size(); ++i) {
    const Json& n = (*nodes)[i];
    const std::string field = Field("nodes", i);
    if (!n.is_object()) return Status::InvalidArgument("must be an object", field);
    Node& node = nodes_[i];
    if (const auto name = n.find("name"); name != n.end() && name->is_string()) {
      node.name = name->get<std::string>();
    }
    if (n.contains("mesh")) {
      std::uint64_t mesh = 0;
      if (Status s = GetIndex(n, "mesh", field, std::nullopt, &mesh); !s.ok()) return s;
      node.mesh = static_cast<int>(std::min<std::uint64_t>(mesh, 1u << 30));
    }
    if (const auto m = n.find("matrix"); m != n.end()) {
      double v[16];
      if (Status s = GetNumbers(*m, 16, field + ".matrix", v); !s.ok()) return s;
      for (int c = 0; c < 4; ++c) {
        for (int r = 0; r < 4; ++r) node.local(r, c) = v[c * 4 + r];  // column-major
      }
    } else {
      double t[3] = {0, 0, 0}, q[4] = {0, 0, 0, 1}, sc[3] = {1, 1, 1};
      if (const auto it = n.find("translation"); it != n.end()) {
        if (Status s = GetNumbers(*it, 3, field + ".translation", t); !s.ok()) return s;
      }
      if (const auto it = n.find("rotation"); it != n.end()) {
        if (Status s = GetNumbers(*it, 4, field + ".rotation", q); !s.ok()) return s;
      }
      if (const auto it = n.find("scale"); it != n.end()) {
        if (Status s = GetNumbers(*it, 3, field + ".scale", sc); !s.ok()) return s;
      }
      Eigen::Quaterniond quat(q[3], q[0], q[1], q[2]);  // glTF stores (x, y, z, w)
      const double qn = quat.norm();
      if (!(qn > 1e-12))
        return Status::InvalidArgument("must be a non-zero quaternion", field + ".rotation");
      quat.coeffs() /= qn;
      node.local.setIdentity();
      node.local.topLeftCorner<3, 3>() =
          quat.toRotationMatrix() * Eigen::Vector3d(sc[0], sc[1], sc[2]).asDiagonal();
      node.local.topRightCorner<3, 1>() = Eigen::Vector3d(t[0], t[1], t[2]);
    }
  }
  for (std::size_t i = 0; i < nodes->size(); ++i) {
    const Json& n = (*nodes)[i];
    const auto children = n.find("children");
    if (children == n.end()) continue;
    const std::string field = Field("nodes", i) + ".children";
    if (!children->is_array()) return Status::InvalidArgument("must be an array", field);
    for (const Json& c : *children) {
      if (!c.is_number_unsigned() || c.get<std::uint64_t>() >= nodes_.size()) {
        return Status::InvalidArgument("child index out of range", field);
      }
      const auto child = static_cast<std::size_t>(c.get<std::uint64_t>());
      if (child == i) return Status::InvalidArgument("a node cannot be its own child", field);
      if (nodes_[child].parent >= 0) {
        return Status::InvalidArgument("node " + std::to_string(child) + " has two parents", field);
      }
      nodes_[child].parent = static_cast<int>(i);
    }
  }
  // Cycles: every chain must reach a root within nodes_.size() steps.
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    int at = static_cast<int>(i);
    std::size_t steps = 0;
    while (at >= 0) {
      at = nodes_[static_cast<std::size_t>(at)].parent;
      if (++steps > nodes_.size())
        return Status::InvalidArgument("the node hierarchy has a cycle", "nodes");
    }
  }
  return Status::Ok();
}

Result<Eigen::Matrix4d> GltfFile::NodeWorld(int node) const {
  if (node < 0 || static_cast<std::size_t>(node) >= nodes_.size()) {
    return Unexpected(Status::InvalidArgument("node index out of range", "nodes"));
  }
  Eigen::Matrix4d world = Eigen::Matrix4d::Identity();
  for (int at = node; at >= 0; at = nodes_[static_cast<std::size_t>(at)].parent) {
    world = nodes_[static_cast<std::size_t>(at)].local * world;
  }
  if (!world.allFinite())
    return Unexpected(Status::InvalidArgument("the world transform is not finite",
                                              Field("nodes", static_cast<std::size_t>(node))));
  return world;
}

Result<int> GltfFile::MeshNode(int mesh, int requested_node) const {
  if (requested_node >= 0) {
    if (static_cast<std::size_t>(requested_node) >= nodes_.size() ||
        nodes_[static_cast<std::size_t>(requested_node)].mesh != mesh) {
      return Unexpected(Status::InvalidArgument("the node does not instance the mesh", "node"));
    }
    return requested_node;
  }
  int found = -1;
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    if (nodes_[i].mesh != mesh) continue;
    if (found >= 0) {
      return Unexpected(Status::InvalidArgument(
          "the mesh is instanced by several nodes; name one in the spec", "node"));
    }
    found = static_cast<int>(i);
  }
  return found;  // -1: not instanced; the mesh frame is the world frame
}

Result<int> GltfFile::NodeByName(std::string_view name, const std::string& field) const {
  int found = -1;
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    if (nodes_[i].name != name) continue;
    if (found >= 0) {
      return Unexpected(
          Status::InvalidArgument("several nodes are named '" + std::string(name) + "'", field));
    }
    found = static_cast<int>(i);
  }
  if (found < 0)
    return Unexpected(Status::NotFound("no node is named '" + std::string(name) + "'", field));
  return found;
}

// The primitive's accessors, checked against each other.
struct PrimitiveAccessors {
  Accessor position;
  std::vector<std::optional<Accessor>> targets;
  std::vector<std::string> names;
  std::optional<Accessor> indices;
  Eigen::Matrix4d world = Eigen::Matrix4d::Identity();
};

Result<PrimitiveAccessors> OpenPrimitive(GltfFile& file, int mesh_index, int primitive_index,
                                         int node, bool want_indices) {
  if (mesh_index < 0 || primitive_index < 0) {
    return Unexpected(Status::InvalidArgument("must be non-negative", "mesh"));
  }
  Result<const Json*> mesh = file.Object("meshes", static_cast<std::uint64_t>(mesh_index));
  if (!mesh) return Unexpected(mesh.error());
  const std::string mesh_field = Field("meshes", static_cast<std::size_t>(mesh_index));
  const auto prims = (*mesh)->find("primitives");
  if (prims == (*mesh)->end() || !prims->is_array() ||
      static_cast<std::size_t>(primitive_index) >= prims->size()) {
    return Unexpected(
        Status::InvalidArgument("primitive index out of range", mesh_field + ".primitives"));
  }
  const Json& prim = (*prims)[static_cast<std::size_t>(primitive_index)];
  const std::string prim_field =
      mesh_field + Field(".primitives", static_cast<std::size_t>(primitive_index));
  if (!prim.is_object())
    return Unexpected(Status::InvalidArgument("must be an object", prim_field));
  const auto attributes = prim.find("attributes");
  if (attributes == prim.end() || !attributes->is_object()) {
    return Unexpected(Status::InvalidArgument("must be an object", prim_field + ".attributes"));
  }
  PrimitiveAccessors out;
  std::uint64_t position = 0;
  if (Status s =
          GetIndex(*attributes, "POSITION", prim_field + ".attributes", std::nullopt, &position);
      !s.ok()) {
    return Unexpected(s);
  }
  Result<Accessor> pos = file.GetAccessor(position);
  if (!pos) return Unexpected(pos.error());
  if (pos->num_components != 3) {
    return Unexpected(Status::InvalidArgument("POSITION must be VEC3", pos->field + ".type"));
  }
  out.position = *pos;
  if (const auto targets = prim.find("targets"); targets != prim.end()) {
    if (!targets->is_array())
      return Unexpected(Status::InvalidArgument("must be an array", prim_field + ".targets"));
    if (targets->size() > kMaxRigBlendshapes) {
      return Unexpected(Status::InvalidArgument("too many morph targets", prim_field + ".targets"));
    }
    for (std::size_t t = 0; t < targets->size(); ++t) {
      const Json& target = (*targets)[t];
      const std::string tf = prim_field + Field(".targets", t);
      if (!target.is_object()) return Unexpected(Status::InvalidArgument("must be an object", tf));
      if (!target.contains("POSITION")) {
        out.targets.emplace_back();  // e.g. a NORMAL-only target: zero position deltas
        continue;
      }
      std::uint64_t index = 0;
      if (Status s = GetIndex(target, "POSITION", tf, std::nullopt, &index); !s.ok())
        return Unexpected(s);
      Result<Accessor> acc = file.GetAccessor(index);
      if (!acc) return Unexpected(acc.error());
      if (acc->num_components != 3) {
        return Unexpected(
            Status::InvalidArgument("target POSITION must be VEC3", acc->field + ".type"));
      }
      if (acc->count != out.position.count) {
        return Unexpected(Status::InvalidArgument("morph target has " + std::to_string(acc->count) +
                                                      " vertices, the mesh " +
                                                      std::to_string(out.position.count),
                                                  tf + ".POSITION"));
      }
      out.targets.emplace_back(*acc);
    }
  }
  if (!out.targets.empty()) {
    const auto extras = (*mesh)->find("extras");
    const Json* names = nullptr;
    if (extras != (*mesh)->end() && extras->is_object()) {
      const auto it = extras->find("targetNames");
      if (it != extras->end()) names = &*it;
    }
    if (names == nullptr) {
      return Unexpected(
          Status::InvalidArgument("the mesh has morph targets but no extras.targetNames",
                                  mesh_field + ".extras.targetNames"));
    }
    if (!names->is_array()) {
      return Unexpected(Status::InvalidArgument("must be an array of strings",
                                                mesh_field + ".extras.targetNames"));
    }
    if (names->size() != out.targets.size()) {
      return Unexpected(
          Status::InvalidArgument("has " + std::to_string(names->size()) + " names for " +
                                      std::to_string(out.targets.size()) + " morph targets",
                                  mesh_field + ".extras.targetNames"));
    }
    for (std::size_t i = 0; i < names->size(); ++i) {
      const Json& n = (*names)[i];
      if (!n.is_string() || n.get<std::string>().empty()) {
        return Unexpected(Status::InvalidArgument("must be a non-empty string",
                                                  mesh_field + Field(".extras.targetNames", i)));
      }
      out.names.push_back(n.get<std::string>());
    }
  }
  if (want_indices && prim.contains("indices")) {
    std::uint64_t index = 0;
    if (Status s = GetIndex(prim, "indices", prim_field, std::nullopt, &index); !s.ok())
      return Unexpected(s);
    Result<Accessor> acc = file.GetAccessor(index);
    if (!acc) return Unexpected(acc.error());
    if (acc->num_components != 1 ||
        (acc->component_type != kUnsignedByte && acc->component_type != kUnsignedShort &&
         acc->component_type != kUnsignedInt)) {
      return Unexpected(Status::InvalidArgument("indices must be unsigned SCALAR", acc->field));
    }
    out.indices = *acc;
  }
  Result<int> mesh_node = file.MeshNode(mesh_index, node);
  if (!mesh_node) return Unexpected(mesh_node.error());
  if (*mesh_node >= 0) {
    Result<Eigen::Matrix4d> world = file.NodeWorld(*mesh_node);
    if (!world) return Unexpected(world.error());
    out.world = *world;
  }
  return out;
}

Result<GltfFile*> OpenFile(GltfFile& file, std::span<const std::uint8_t> glb,
                           const GltfLoadOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return Unexpected(s);
  if (Status s = file.Open(glb, options); !s.ok()) return Unexpected(s);
  if (Status s = file.CheckExtensions(); !s.ok()) return Unexpected(s);
  if (Status s = file.ReadNodes(); !s.ok()) return Unexpected(s);
  return &file;
}

// The "name" member of a glTF object, or "" when absent or not a string.
std::string NameOf(const Json& object) {
  if (!object.is_object()) return {};
  const auto name = object.find("name");
  return name != object.end() && name->is_string() ? name->get<std::string>() : std::string();
}

GlbMeshInfo MeshInfo(const Json& mesh) {
  GlbMeshInfo info;
  info.name = NameOf(mesh);
  const auto prims = mesh.is_object() ? mesh.find("primitives") : mesh.end();
  if (!mesh.is_object() || prims == mesh.end() || !prims->is_array()) return info;
  info.primitives = prims->size();
  if (prims->empty() || !(*prims)[0].is_object()) return info;
  const Json& p0 = (*prims)[0];
  if (const auto targets = p0.find("targets"); targets != p0.end() && targets->is_array()) {
    info.morph_targets = targets->size();
  }
  return info;
}

bool ParseDouble(std::string_view text, double* out) {
  while (!text.empty() && text.front() == ' ') text.remove_prefix(1);
  while (!text.empty() && text.back() == ' ') text.remove_suffix(1);
  if (text.empty()) return false;
  if (text.front() == '+') text.remove_prefix(1);
  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), *out);
  return ec == std::errc() && ptr == text.data() + text.size() && std::isfinite(*out);
}

}  // namespace

Status GltfLoadOptions::Validate() const {
  if (max_decoded_bytes == 0)
    return Status::InvalidArgument("must be positive", "max_decoded_bytes");
  if (max_objects == 0) return Status::InvalidArgument("must be positive", "max_objects");
  return Status::Ok();
}

Result<LandmarkRef> ParseLandmarkRef(std::string_view text) {
  LandmarkRef ref;
  if (text.starts_with("node:")) {
    ref.kind = LandmarkRef::Kind::kNode;
    ref.node = std::string(text.substr(5));
    if (ref.node.empty() || ref.node.size() > kMaxNameLength) {
      return Unexpected(Status::InvalidArgument("node: needs a node name"));
    }
    return ref;
  }
  if (text.find(',') != std::string_view::npos) {
    ref.kind = LandmarkRef::Kind::kPoint;
    for (int i = 0; i < 3; ++i) {
      const std::size_t comma = text.find(',');
      if ((i < 2) != (comma != std::string_view::npos)) {
        return Unexpected(Status::InvalidArgument("a point landmark is three numbers x,y,z"));
      }
      const std::string_view part = i < 2 ? text.substr(0, comma) : text;
      if (!ParseDouble(part, &ref.point(i))) {
        return Unexpected(
            Status::InvalidArgument("a point landmark is three finite numbers x,y,z"));
      }
      if (i < 2) text.remove_prefix(comma + 1);
    }
    return ref;
  }
  ref.kind = LandmarkRef::Kind::kVertex;
  std::uint64_t v = 0;
  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (text.empty() || ec != std::errc() || ptr != text.data() + text.size() || v > 0xFFFFFFFFu) {
    return Unexpected(Status::InvalidArgument("a landmark is a vertex index, node:NAME or x,y,z"));
  }
  ref.vertex = static_cast<std::uint32_t>(v);
  return ref;
}

Status GltfRigSpec::Validate() const {
  if (mesh < 0) return Status::InvalidArgument("must be non-negative", "mesh");
  if (primitive < 0) return Status::InvalidArgument("must be non-negative", "primitive");
  if (extra_points.size() + 6 > kMaxRigPoints)
    return Status::InvalidArgument("too many points", "extra_points");
  std::unordered_set<std::string> names;
  for (std::string_view n : kRequiredPoints) names.insert(std::string(n));
  names.insert(std::string(kMouthCornerRight));
  for (const auto& extra : extra_points) {
    if (extra.first.empty() || !names.insert(extra.first).second) {
      return Status::InvalidArgument("extra point names must be non-empty and unique",
                                     "extra_points." + extra.first);
    }
  }
  return Status::Ok();
}

Result<Rig> LoadGltfRig(std::span<const std::uint8_t> glb, const GltfRigSpec& spec,
                        const GltfLoadOptions& options) {
  if (Status s = spec.Validate(); !s.ok()) return Unexpected(s);
  GltfFile file;
  if (Result<GltfFile*> opened = OpenFile(file, glb, options); !opened)
    return Unexpected(opened.error());
  Result<PrimitiveAccessors> prim =
      OpenPrimitive(file, spec.mesh, spec.primitive, spec.node, false);
  if (!prim) return Unexpected(prim.error());

  std::vector<std::pair<std::string, const LandmarkRef*>> refs = {
      {std::string(kUpperLip), &spec.upper_lip},
      {std::string(kLowerLip), &spec.lower_lip},
      {std::string(kMouthCornerLeft), &spec.mouth_corner_left},
      {std::string(kPupilLeft), &spec.pupil_left},
      {std::string(kPupilRight), &spec.pupil_right}};
  if (spec.mouth_corner_right)
    refs.emplace_back(std::string(kMouthCornerRight), &*spec.mouth_corner_right);
  for (const auto& [name, ref] : spec.extra_points) refs.emplace_back(name, &ref);

  const std::size_t num_points = refs.size();
  const std::size_t num_targets = prim->targets.size();
  Rig rig;
  rig.name = spec.name;
  rig.neutral.resize(3, static_cast<Eigen::Index>(num_points));
  std::unordered_set<std::string> seen;
  for (std::size_t t = 0; t < num_targets; ++t) {
    Blendshape shape;
    shape.source_name = prim->names[t];
    shape.name = CanonicalBlendshapeName(shape.source_name);
    if (!seen.insert(shape.name).second) {
      return Unexpected(Status::InvalidArgument(
          "duplicate morph target name '" + shape.name + "' (source '" + shape.source_name + "')",
          Field("meshes", static_cast<std::size_t>(spec.mesh)) + Field(".extras.targetNames", t)));
    }
    shape.deltas.setZero(3, static_cast<Eigen::Index>(num_points));
    rig.blendshapes.push_back(std::move(shape));
  }
  const Eigen::Matrix3d linear = prim->world.topLeftCorner<3, 3>();
  const Eigen::Vector3d translation = prim->world.topRightCorner<3, 1>();
  for (std::size_t p = 0; p < num_points; ++p) {
    const auto& [name, ref] = refs[p];
    const std::string field = "landmarks." + name;
    rig.points.push_back(name);
    const auto col = static_cast<Eigen::Index>(p);
    switch (ref->kind) {
      case LandmarkRef::Kind::kPoint:
        rig.neutral.col(col) = ref->point;
        break;
      case LandmarkRef::Kind::kNode: {
        Result<int> node = file.NodeByName(ref->node, field);
        if (!node) return Unexpected(node.error());
        Result<Eigen::Matrix4d> world = file.NodeWorld(*node);
        if (!world) return Unexpected(world.error());
        rig.neutral.col(col) = world->topRightCorner<3, 1>();
        break;
      }
      case LandmarkRef::Kind::kVertex: {
        if (ref->vertex >= prim->position.count) {
          return Unexpected(Status::InvalidArgument(
              "vertex " + std::to_string(ref->vertex) + " is out of range (the primitive has " +
                  std::to_string(prim->position.count) + " vertices)",
              field));
        }
        Result<Eigen::Vector3d> q = file.ReadVec3(prim->position, ref->vertex);
        if (!q) return Unexpected(q.error());
        rig.neutral.col(col) = linear * *q + translation;
        for (std::size_t t = 0; t < num_targets; ++t) {
          if (!prim->targets[t]) continue;
          Result<Eigen::Vector3d> d = file.ReadVec3(*prim->targets[t], ref->vertex);
          if (!d) return Unexpected(d.error());
          rig.blendshapes[t].deltas.col(col) = linear * *d;
        }
        break;
      }
    }
  }
  if (Status s = ValidateRig(rig); !s.ok()) return Unexpected(s);
  return rig;
}

Result<GlbInfo> InspectGlb(std::span<const std::uint8_t> glb, const GltfLoadOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return Unexpected(s);
  GltfFile file;
  if (Status s = file.Open(glb, options); !s.ok()) return Unexpected(s);
  const Json& doc = file.doc();
  GlbInfo info;
  if (const auto meshes = doc.find("meshes"); meshes != doc.end()) {  // an array (Open)
    for (const Json& mesh : *meshes) {
      info.meshes.push_back(MeshInfo(mesh));
      if (info.first_morph_mesh < 0 && info.meshes.back().morph_targets > 0) {
        info.first_morph_mesh = static_cast<int>(info.meshes.size() - 1);
      }
    }
  }
  if (const auto scenes = doc.find("scenes"); scenes != doc.end() && scenes->is_array()) {
    std::size_t scene = 0;
    if (const auto s = doc.find("scene"); s != doc.end() && s->is_number_unsigned()) {
      scene = s->get<std::size_t>();
    }
    if (scene < scenes->size()) info.scene_name = NameOf((*scenes)[scene]);
  }
  return info;
}

Result<GltfPrimitiveData> ReadGltfPrimitive(std::span<const std::uint8_t> glb, int mesh,
                                            int primitive, const GltfLoadOptions& options) {
  GltfFile file;
  if (Result<GltfFile*> opened = OpenFile(file, glb, options); !opened)
    return Unexpected(opened.error());
  Result<PrimitiveAccessors> prim = OpenPrimitive(file, mesh, primitive, -1, true);
  if (!prim) return Unexpected(prim.error());
  GltfPrimitiveData out;
  out.world = prim->world;
  out.target_names = prim->names;
  const auto n = static_cast<Eigen::Index>(prim->position.count);
  out.positions.resize(3, n);
  for (Eigen::Index v = 0; v < n; ++v) {
    Result<Eigen::Vector3d> q = file.ReadVec3(prim->position, static_cast<std::uint64_t>(v));
    if (!q) return Unexpected(q.error());
    out.positions.col(v) = q->cast<float>();
  }
  for (const std::optional<Accessor>& target : prim->targets) {
    Eigen::Matrix3Xf deltas = Eigen::Matrix3Xf::Zero(3, n);
    if (target) {
      for (Eigen::Index v = 0; v < n; ++v) {
        Result<Eigen::Vector3d> d = file.ReadVec3(*target, static_cast<std::uint64_t>(v));
        if (!d) return Unexpected(d.error());
        deltas.col(v) = d->cast<float>();
      }
    }
    out.targets.push_back(std::move(deltas));
  }
  if (prim->indices) {
    const Accessor& a = *prim->indices;
    if (a.data.empty())
      return Unexpected(Status::InvalidArgument("indices need a bufferView", a.field));
    out.indices.resize(static_cast<std::size_t>(a.count));
    for (std::uint64_t i = 0; i < a.count; ++i) {
      const std::uint64_t v = ReadIndexValue(a.data.data() + i * a.stride, a.component_size);
      if (v >= prim->position.count) {
        return Unexpected(
            Status::InvalidArgument("index " + std::to_string(i) + " is out of range", a.field));
      }
      out.indices[static_cast<std::size_t>(i)] = static_cast<std::uint32_t>(v);
    }
  }
  return out;
}

}  // namespace smiled
