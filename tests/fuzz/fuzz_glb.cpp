// libFuzzer target: the GLB importer, smiled::InspectGlb, LoadGltfRig and ReadGltfPrimitive
// (core/include/smiled/rig_io.h), which read the model/gltf-binary body of POST /v1/rigs.
// rig_io.h promises an error, never a crash, for any byte string. The landmarks are vertex
// indices 0..5 and a node name, so a well-formed seed reaches the whole import; the first
// input byte picks mesh/primitive 0 or 1 for ReadGltfPrimitive.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <span>

#include "smiled/rig.h"
#include "smiled/rig_io.h"

namespace {

smiled::LandmarkRef Vertex(std::uint32_t v) {
  smiled::LandmarkRef r;
  r.kind = smiled::LandmarkRef::Kind::kVertex;
  r.vertex = v;
  return r;
}

smiled::LandmarkRef Node(const char* name) {
  smiled::LandmarkRef r;
  r.kind = smiled::LandmarkRef::Kind::kNode;
  r.node = name;
  return r;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::span<const std::uint8_t> glb(data, size);
  // The server's limits, smaller decode cap so that one input cannot take seconds.
  smiled::GltfLoadOptions options;
  options.max_decoded_bytes = std::size_t{64} << 20;

  // InspectGlb (the upload defaults) must never crash either, and must name a mesh that
  // exists when it names one.
  if (auto info = smiled::InspectGlb(glb, options); info) {
    if (info->first_morph_mesh >= static_cast<int>(info->meshes.size())) {
      std::fprintf(stderr, "InspectGlb named a mesh past the end\n");
      std::abort();
    }
  }

  smiled::GltfRigSpec spec;
  spec.name = "fuzz";
  spec.upper_lip = Vertex(0);
  spec.lower_lip = Vertex(1);
  spec.mouth_corner_left = Vertex(2);
  spec.mouth_corner_right = Vertex(3);
  spec.pupil_left = Vertex(4);
  spec.pupil_right = Node("eye");
  smiled::Result<smiled::Rig> rig = smiled::LoadGltfRig(glb, spec, options);
  if (rig && !smiled::ValidateRig(*rig).ok()) {
    std::fprintf(stderr, "LoadGltfRig returned a rig that fails ValidateRig\n");
    std::abort();
  }
  if (rig) {
    // What POST /v1/rigs does next: store it in the compact form, and reload it.
    smiled::Result<smiled::Rig> again = smiled::ParseCompactRig(smiled::WriteCompactRig(*rig));
    if (!again) {
      std::fprintf(stderr, "an imported rig does not reload from its compact form: %s\n",
                   again.error().ToString().c_str());
      std::abort();
    }
  }
  const int which = size > 0 ? (data[size - 1] & 1) : 0;
  (void)smiled::ReadGltfPrimitive(glb, which, 0, options);
  (void)smiled::ReadGltfPrimitive(glb, 0, which, options);
  return 0;
}
