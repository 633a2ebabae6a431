// smiled/gltf_write.h — smile clips (smiled/animation.h) written into a rig's own GLB as
// glTF 2.0 animations on the mesh's morph-target weights (DESIGN §13 "glTF").
//
// The asset is kept as it is: every buffer, buffer view, accessor and extension
// (EXT_meshopt_compression, KHR_mesh_quantization, their fallback buffers) is left alone.
// The writer only appends, to the GLB's binary chunk (buffers[0], created when the file has
// none), one float time accessor and one float weight accessor per clip, each in its own
// buffer view at a 4-byte aligned offset, and fixes up buffers[0].byteLength; then one
// animation per clip, a LINEAR sampler (input = the clip's times, output = for each time
// the weights of ALL morph targets of the mesh in the file's target order, 0 for shapes
// the clip does not move) and one `weights` channel per node that instances the mesh.
// The clips' animations follow the asset's own, in clip order; a clip whose name is taken
// (by the asset or an earlier clip) is named "<name> (2)", "<name> (3)"...
// The JSON chunk is written again (nlohmann-json: keys sorted, so equal inputs give equal
// bytes); chunks after the binary one are kept verbatim.
//
// Errors (never a crash, for any byte string): InvalidArgument / DataLoss for a container
// that is not a GLB or is truncated (as LoadGltfRig); InvalidArgument (field "mesh") for a
// mesh index that is absent, a primitive whose morph-target count differs from
// `target_names`, a clip shape that is not one of `target_names`, or clip curves of the
// wrong length; FailedPrecondition when no node instances the mesh (nothing to animate);
// Unimplemented when buffers[0] is an external file (no binary chunk to append to);
// OutOfRange when the result would exceed a GLB's 4 GiB limit.
//
// Thread-safety: a free function on values; safe from any thread.
#ifndef SMILED_GLTF_WRITE_H_
#define SMILED_GLTF_WRITE_H_

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "smiled/animation.h"
#include "smiled/status.h"

namespace smiled {

struct NamedClip {
  std::string name;  // the animation's name
  Clip clip;         // shapes: names among the target names
};

// `glb` with one animation per clip on the morph weights of meshes[mesh] (see above).
// `target_names[i]` names morph target i of the mesh's primitives (the rig's blendshape
// names, which LoadGltfRig gives in target order).
Result<std::vector<std::uint8_t>> AppendMorphAnimations(std::span<const std::uint8_t> glb, int mesh,
                                                        std::span<const std::string> target_names,
                                                        std::span<const NamedClip> clips);

}  // namespace smiled

#endif  // SMILED_GLTF_WRITE_H_
