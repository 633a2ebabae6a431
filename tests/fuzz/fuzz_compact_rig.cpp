// libFuzzer target: smiled::ParseCompactRig (core/include/smiled/rig_io.h), the parser of
// the compact rig JSON that POST /v1/rigs and POST /v1/solve take from clients.
// Oracles: no crash / sanitizer report for any bytes; a rig that parses passes
// ValidateRig() and survives WriteCompactRig -> ParseCompactRig -> WriteCompactRig
// unchanged (the "reloaded bit for bit" promise of rig_io.h).
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

#include "smiled/rig.h"
#include "smiled/rig_io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  // The API's strict options accept a subset of what the defaults accept.
  smiled::CompactRigOptions strict;
  strict.reject_unknown_fields = true;
  strict.min_name_length = 1;
  strict.max_name_length = 128;
  strict.max_blendshape_name_length = 128;
  strict.min_blendshapes = 1;
  strict.max_blendshapes = 1024;
  const bool strict_ok = smiled::ParseCompactRig(text, strict).has_value();
  smiled::Result<smiled::Rig> rig = smiled::ParseCompactRig(text);
  if (strict_ok && !rig) {
    std::fprintf(stderr, "strict options accepted a rig the defaults refuse\n");
    std::abort();
  }
  if (!rig) return 0;
  if (!smiled::ValidateRig(*rig).ok()) {
    std::fprintf(stderr, "ParseCompactRig returned a rig that fails ValidateRig\n");
    std::abort();
  }
  const std::string once = smiled::WriteCompactRig(*rig);
  smiled::Result<smiled::Rig> again = smiled::ParseCompactRig(once);
  if (!again) {
    std::fprintf(stderr, "WriteCompactRig output does not parse: %s\n",
                 again.error().ToString().c_str());
    std::abort();
  }
  if (smiled::WriteCompactRig(*again) != once) {
    std::fprintf(stderr, "compact rig round trip is not stable\n");
    std::abort();
  }
  return 0;
}
