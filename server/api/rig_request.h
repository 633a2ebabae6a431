// server/api/rig_request.h — parsing the requests of the rig routes (rig_routes.cpp,
// solve_routes.cpp; proto/openapi.json): rig bodies, GLB upload parameters, solve options
// and targets. Everything is checked before any work is done, and every bad field is
// collected in an Errors list, so that one 422 names all of them (capped at 100).
//
// Thread-safety: free functions on values; Errors is a per-request value.
#ifndef SMILED_SERVER_API_RIG_REQUEST_H_
#define SMILED_SERVER_API_RIG_REQUEST_H_

#include <array>
#include <cstddef>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "server/api/api_util.h"
#include "server/http/http.h"
#include "server/rigs/rig_cache.h"
#include "smiled/features.h"
#include "smiled/rig.h"
#include "smiled/rig_io.h"
#include "smiled/solver.h"
#include "smiled/status.h"

namespace smiled::server::rig_api {

// Limits of the contract (proto/openapi.json).
inline constexpr std::size_t kSolveBodyBytes = std::size_t{1} << 20;
inline constexpr std::size_t kMaxTargets = 1000;
inline constexpr int kDefaultMaxIterations = 50;
inline constexpr int kMaxIterations = 1000;
inline constexpr double kDefaultRegularization = 0.001;
inline constexpr double kMaxRegularization = 1e6;
inline constexpr double kMaxFeatureWeight = 1e6;
// The largest lip_corner_extension / dental_show of a solve target (IPD units; a face's are
// below 1): beyond about 1e153 the residual's square overflows, and the answer had nulls.
inline constexpr double kMaxTargetLength = 1e6;
inline constexpr std::size_t kMaxRigNameLength = 128;
inline constexpr std::size_t kMaxBlendshapeNameLength = 128;
inline constexpr std::size_t kMaxCompactBlendshapes = 1024;
inline constexpr std::size_t kMaxListedErrors = 100;

// The schema CompactRig of the contract, as core's parser options: unknown fields refused,
// names of 1..128 characters, 1..1024 blendshapes.
CompactRigOptions ContractCompactRigOptions();

// The field errors of one request, all reported at once (the first kMaxListedErrors
// listed, all counted).
class Errors {
 public:
  void Add(std::string path, std::string message);
  void Add(const Status& s) { Add(s.field(), s.message()); }
  bool empty() const { return count_ == 0; }
  // The 422 problem: "invalid <what>: <path> <message>" for one error, else a count.
  HttpResponse Reply(std::string_view what) const;

 private:
  std::vector<FieldError> list_;
  std::size_t count_ = 0;
};

// 404 naming path.id.
HttpResponse RigNotFound(const std::string& id);
// Whether `id` can be a rig id at all (the contract's RigId pattern).
bool ValidRigId(const std::string& id);
// The registered rig named by the first path parameter: 404 when invalid or absent,
// the storage problem otherwise.
Parsed<std::shared_ptr<const RegisteredRig>> LookupRig(RigCache& rigs, const HttpRequest& req);

// The Content-Type's media type, lower case, without parameters.
std::string MediaType(const HttpRequest& req);
// application/json or any +json type.
bool IsJsonMedia(const std::string& media);

// The contract's Rig object of a registered rig.
nlohmann::json RigJson(const RegisteredRig& r);

// A compact rig object (the body of POST /v1/rigs, or "rig" of POST /v1/solve), read by
// core under ContractCompactRigOptions(). Fields are prefixed with `prefix` ("" or
// "rig"); the 422 says "invalid <what>".
Parsed<Rig> ParseRigObject(const nlohmann::json& j, const std::string& prefix,
                           std::string_view what);

// ---- GLB uploads ----------------------------------------------------------------------

// The query of a model/gltf-binary upload, checked (every bad parameter in `errors`).
struct GlbUploadQuery {
  GltfRigSpec spec;                 // the landmarks; mesh and name still to be defaulted
  std::optional<int> mesh;          // ?mesh=
  std::optional<std::string> name;  // ?name=
  std::optional<Eigen::Vector3d> up;
};
// The parameters every GLB upload accepts (for CheckQuery).
GlbUploadQuery ParseGlbUploadQuery(const HttpRequest& req, Errors* errors);

// Fills spec.mesh and spec.name: the ones asked for, else what InspectGlb() reads (the first
// mesh with morph targets; the default scene's name, else that mesh's, cut to 128 bytes;
// else "rig"). A GLB InspectGlb() refuses keeps mesh 0: LoadGltfRig() then names the fault.
void ApplyGlbDefaults(std::string_view glb, GlbUploadQuery* upload);

// ---- solve requests -------------------------------------------------------------------

// A name as the request gave it, and where.
struct NamedField {
  std::string name;
  std::string field;
};

// The solve options of a request, before they are checked against a rig. `given` is false
// when the request has no options at all: then the default smile solve applies
// (smiled/smile_defaults.h; issue 20) and the other fields are unused.
struct SolveOptionsInput {
  bool given = false;
  std::optional<std::vector<NamedField>> blendshapes;
  std::vector<std::array<NamedField, 2>> symmetric;
  double regularization = kDefaultRegularization;
  std::vector<std::pair<NamedField, double>> w0;
  Eigen::Vector3d feature_weights = Eigen::Vector3d::Ones();
  int max_iterations = kDefaultMaxIterations;
};

// The "options" object of a solve body (fields prefixed with `prefix`).
SolveOptionsInput ParseOptionsJson(const nlohmann::json& o, const std::string& prefix,
                                   Errors* errors);
// regularization, max_iterations, blendshapes, symmetric of GET /v1/rigs/{id}/smiles
// (`given` when any of them is in the query).
SolveOptionsInput ParseOptionsQuery(const HttpRequest& req, Errors* errors);
// The "targets" array of a solve body: 1..1000 feature points in the plausible ranges, each
// with optional per-side overrides `left` / `right` ({lip_corner_angle,
// lip_corner_extension}, the same bounds; a member not given takes the target's value;
// dental_show is shared by both corners, so it is refused there). `sides` gets one entry
// per target (empty SideTargets without overrides); whether the rig and options can honour
// a `right` override is checked later (CheckSideTargets, rig_solve.h).
std::vector<FeatureVector> ParseTargets(const nlohmann::json& body, Errors* errors,
                                        std::vector<SideTargets>* sides);

}  // namespace smiled::server::rig_api

#endif  // SMILED_SERVER_API_RIG_REQUEST_H_
