// smiled/rig_io.h — reading and writing rigs (DESIGN §5 "Rig formats").
//
// Two input forms, both from bytes (core does no I/O):
//  - the compact JSON form of ../shared/rigs/facecap.rig.json: named control points, one
//    object of per-point deltas per named blendshape, optional "up", optional
//    "correctives"; WriteCompactRig() writes the same form, so any rig (an imported GLB
//    included) can be stored as compact JSON and reloaded bit for bit;
//  - glTF 2.0 binary (GLB) plus a landmark spec saying which vertex / node / point each
//    control point is. The GLB container and the needed glTF objects are read directly
//    (nlohmann-json inside the .cpp; Debian's tinygltf 2.7 rejects meshopt files whose
//    fallback buffer has no bytes). Supported: EXT_meshopt_compression (ATTRIBUTES /
//    TRIANGLES / INDICES, filters NONE / OCTAHEDRAL / QUATERNION / EXPONENTIAL, through
//    meshoptimizer), KHR_mesh_quantization (any integer component type, normalized or
//    not), sparse accessors, morph targets named by mesh.extras.targetNames (`_L`/`_R` →
//    `Left`/`Right`, the file's name kept as source_name), TRS and matrix node transforms
//    over the whole parent chain, so the rig comes out in the glTF world frame (up = +Y).
//    Required extensions that only affect textures or materials (KHR_texture_basisu,
//    KHR_texture_transform, EXT_texture_webp, EXT_texture_avif, KHR_materials_*) are
//    ignored since no geometry depends on them; any other required extension (e.g.
//    KHR_draco_mesh_compression) is UNIMPLEMENTED, naming every such extension.
//    InspectGlb() reads the same container for the upload defaults (mesh, name).
//
// Errors (never a crash, for any byte string): INVALID_ARGUMENT for malformed content (with
// a field path such as "blendshapes[3].deltas.upper_lip" or "accessors[8].count"),
// DATA_LOSS for a broken container (not a whole GLB: truncated, bad chunk lengths, a
// buffer view past its buffer, meshopt data that fails to decode), UNIMPLEMENTED for
// unsupported extensions or features, NOT_FOUND for a landmark node name that is absent.
//
// Thread-safety: free functions on values; safe from any thread.
#ifndef SMILED_RIG_IO_H_
#define SMILED_RIG_IO_H_

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json_fwd.hpp>

#include "smiled/rig.h"
#include "smiled/status.h"

namespace smiled {

// ---- compact JSON ------------------------------------------------------------------------

// How strictly the compact form is read. The defaults read files (extra annotations
// ignored, core's limits); the HTTP API tightens them to its contract (proto/openapi.json
// CompactRig).
struct CompactRigOptions {
  // Refuse members the compact form does not define, at the top level (besides the
  // annotations "frame", "source", "description", "control_point_note"), in blendshapes[i]
  // and in correctives[i]: INVALID_ARGUMENT "is not a known field" naming the first.
  // Off: they are ignored.
  bool reject_unknown_fields = false;
  // "name", when present, must have min_name_length..max_name_length characters
  // (NameLength: code points, as the contract's maxLength).
  std::size_t min_name_length = 0;
  std::size_t max_name_length = kMaxNameLength;
  // The longest blendshapes[i].name accepted, in characters (NameLength).
  std::size_t max_blendshape_name_length = kMaxNameLength;
  // How many blendshapes "blendshapes" must hold.
  std::size_t min_blendshapes = 0;
  std::size_t max_blendshapes = kMaxRigBlendshapes;

  // INVALID_ARGUMENT unless min <= max for each bound and every maximum is within core's
  // limits (kMaxNameLength, kMaxRigBlendshapes).
  Status Validate() const;
};

// Parses the compact form:
//   {"name": "...", "units": "cm", "up": [0,1,0],                       (all optional)
//    "control_points": {"upper_lip": [x,y,z], ...},                       (required five)
//    "blendshapes": [{"name": "mouthSmileLeft", "source_name": "mouthSmile_L",
//                     "deltas": {"upper_lip": [dx,dy,dz], ...}}, ...],
//    "correctives": [{"name": "...", "shapes": ["jawOpen", "mouthSmileLeft"],
//                     "deltas": {...}}]}                                  (optional)
// A point missing from a shape's deltas has zero delta; a delta for an unknown point is an
// error. source_name defaults to name. Control points keep the text's order. The result
// passes ValidateRig(). Errors: INVALID_ARGUMENT naming the first bad field (also for
// options that fail Validate(), and for text that is not JSON).
Result<Rig> ParseCompactRig(std::string_view json, const CompactRigOptions& options = {});

// The same from an already parsed JSON value (e.g. a member of a request body), so a
// caller never serialises it again to parse it. Control points come in the value's key
// order (sorted, for nlohmann::json).
Result<Rig> CompactRigFromJson(const nlohmann::json& json, const CompactRigOptions& options = {});

// The compact JSON form of a rig (doubles written with round-trip precision).
// Precondition: ValidateRig(rig).ok().
std::string WriteCompactRig(const Rig& rig);

// ---- glTF binary ---------------------------------------------------------------------------

// Where a control point is in the GLB (DESIGN §6 "landmark").
struct LandmarkRef {
  enum class Kind { kVertex, kNode, kPoint };
  Kind kind = Kind::kVertex;
  std::uint32_t vertex = 0;                         // kVertex: index into the primitive
  std::string node;                                 // kNode: node name, its world origin
  Eigen::Vector3d point = Eigen::Vector3d::Zero();  // kPoint: world-space point
};

// Parses "1453" (vertex), "node:grp_eyeRight" (node origin) or "x,y,z" (world point, three
// finite numbers). INVALID_ARGUMENT otherwise.
Result<LandmarkRef> ParseLandmarkRef(std::string_view text);

// Which mesh holds the face and where each control point is.
struct GltfRigSpec {
  int mesh = 0;       // index into glTF meshes
  int primitive = 0;  // the primitive whose POSITION and targets the vertex indices address
  int node = -1;      // the node instancing the mesh; -1 = the single node that does
                      // (identity transform when no node does)
  std::string name;   // Rig::name
  LandmarkRef upper_lip, lower_lip, mouth_corner_left, pupil_left, pupil_right;
  std::optional<LandmarkRef> mouth_corner_right;
  std::vector<std::pair<std::string, LandmarkRef>> extra_points;  // carried along

  Status Validate() const;
};

struct GltfLoadOptions {
  // Upper bound of decoded bytes (meshopt output) per file; a hostile file cannot make
  // the loader allocate more.
  std::size_t max_decoded_bytes = std::size_t{256} << 20;
  // Maximum number of JSON nodes/meshes/accessors/bufferViews/buffers accepted.
  std::size_t max_objects = 1u << 16;

  Status Validate() const;
};

// Loads a rig from a GLB: control points in the world frame (node transforms applied),
// one blendshape per morph target of the primitive, in file order.
Result<Rig> LoadGltfRig(std::span<const std::uint8_t> glb, const GltfRigSpec& spec,
                        const GltfLoadOptions& options = {});

// What a GLB's container and JSON chunk say about its meshes and scene, read without
// decoding any buffer: the defaults of an upload that names no mesh or rig name.
struct GlbMeshInfo {
  std::string name;               // meshes[i].name; empty when absent or not a string
  std::size_t primitives = 0;     // entries of meshes[i].primitives
  std::size_t morph_targets = 0;  // targets of primitives[0]
};
struct GlbInfo {
  std::vector<GlbMeshInfo> meshes;  // in file order
  // The name of the default scene ("scene", else scenes[0]); empty when absent.
  std::string scene_name;
  // The first mesh whose primitive 0 has morph targets; -1 when none has.
  int first_morph_mesh = -1;
};

// Reads the container (header, chunks) and the JSON chunk of a GLB. Errors as
// LoadGltfRig's for the container (INVALID_ARGUMENT not a GLB / bad JSON, DATA_LOSS
// truncated, UNIMPLEMENTED other versions); never a crash for any byte string.
Result<GlbInfo> InspectGlb(std::span<const std::uint8_t> glb, const GltfLoadOptions& options = {});

// One primitive of a GLB mesh, decoded (for inspection, rendering and tests).
struct GltfPrimitiveData {
  Eigen::Matrix3Xf positions;             // POSITION, dequantised, mesh-local
  std::vector<Eigen::Matrix3Xf> targets;  // per morph target, POSITION deltas (zero if absent)
  std::vector<std::string> target_names;  // mesh.extras.targetNames as in the file
  std::vector<std::uint32_t> indices;     // triangle indices (empty if non-indexed)
  Eigen::Matrix4d world = Eigen::Matrix4d::Identity();  // the instancing node's world matrix
};

Result<GltfPrimitiveData> ReadGltfPrimitive(std::span<const std::uint8_t> glb, int mesh,
                                            int primitive, const GltfLoadOptions& options = {});

}  // namespace smiled

#endif  // SMILED_RIG_IO_H_
