// server/model/model_json.h — the persisted/served model document (GET /v1/model,
// GET /v1/model/versions/{v}): its writer (ModelDocumentToJson) and its parse back into a
// ModelDocument (ParseModelDocument). This file owns the document format, and the wire form
// and plausible range of a face's features.
//
// The document is the DESIGN §6 shape plus what a replica needs to rebuild the model with
// nothing else (DESIGN §10): "training_set" (the used faces' ids, features, means, bins, n
// and se), "scaling" (method and the numbers of the map), "pvl.defaults" (m, n, t, r or
// "auto") and "perception" (DESIGN §11: kernel, θ, fit diagnostics, level boundaries, and
// per level the estimated precision and variety of the default settings). A document
// without "perception" (or with "available": false) still loads: the model then has no
// perception model.
#ifndef SMILED_SERVER_MODEL_MODEL_JSON_H_
#define SMILED_SERVER_MODEL_MODEL_JSON_H_

#include <array>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "server/model/model.h"
#include "smiled/binning.h"
#include "smiled/pvl.h"
#include "smiled/stats.h"
#include "smiled/status.h"

namespace smiled::server {

// The plausible range of each feature of a stimulus face, kFeatureNames order (closed
// intervals; proto/openapi.json Features has the same minimum/maximum). Wide enough for
// every face a rig can show (DESIGN §2: facecap reads within (-2..12 deg, 0.35..0.49,
// 0..0.2); the sweep spans -8..16 deg, 0.34..0.52, 0..0.24), narrow enough that squared
// distances and scalings stay far from overflow.
struct FeatureBound {
  double lower;
  double upper;
  const char* unit;  // for messages: " degrees" or ""
};
inline constexpr FeatureBound kFeatureBounds[3] = {
    {-90.0, 90.0, " degrees"}, {0.0, 2.0, ""}, {0.0, 2.0, ""}};

// Ok when every feature is finite and inside kFeatureBounds. Errors: InvalidArgument naming
// `field` + ".name" and the range.
Status CheckFeatureBounds(const double features[3], const std::string& field);

// {"lip_corner_angle": a, "lip_corner_extension": e, "dental_show": d}
nlohmann::json FeaturesToJson(const double features[3]);
// Reads the three features from `j` (an object); errors name `field` + ".name".
Status FeaturesFromJson(const nlohmann::json& j, const std::string& field, double out[3]);

// A face's features (PUT /v1/faces/{id}): FeaturesFromJson, then CheckFeatureBounds.
Status FaceFeaturesFromJson(const nlohmann::json& j, const std::string& field, double out[3]);

// "scaling": {"method","lower":{features},"upper":{features}[,"mean","sd"]}
nlohmann::json ScalingToJson(const Scaling& scaling);
Result<Scaling> ScalingFromJson(const nlohmann::json& j);

// 16 hex digits of FNV-1a 64 of `text`: stable across builds, platforms and restarts
// (unlike std::hash), for fingerprints and ETags.
std::string StableHash(std::string_view text);

// {"k","reason","detail"[,"p"]} of a k the rebinning rejected.
nlohmann::json RejectionToJson(const KRejection& rejection);

// What a training run found, reported in the document beside what rebuilds the model.
struct ModelReport {
  RebinOptions rebin;  // k_max, alpha, post-hoc method
  std::int64_t min_responses = 0;
  std::int64_t faces = 0;              // stored faces
  std::int64_t responses = 0;          // stored responses
  SuppressionResult suppression;       // used / pending / excluded faces
  RebinResult bins;                    // k > 0
  PvlParams defaults;                  // the default PVL parameters with r resolved
  std::vector<PvlLevelReport> levels;  // one per bin, index order
  // Per bin, the estimated precision and variety of the default settings (empty when the
  // model has no perception model, or `perception_error` says why they are missing).
  std::vector<PerceptionLevelReport> perception_levels;
  std::vector<double> boundaries;  // the perception model's level boundaries
  std::string perception_error;
};

// The kernel name of the perception model in the document ("matern52_ard").
inline constexpr std::string_view kPerceptionKernel = "matern52_ard";

// {"estimated_precision": {"value", "se"}, "variety", "samples"} (NaN → null).
nlohmann::json EstimateToJson(const RegionEstimate& estimate);

// The complete document text (DESIGN §6 GET /v1/model plus "training_set", "scaling",
// "pvl.defaults"); ParseModelDocument(ModelDocumentToJson(doc, report)) gives back doc's
// version, created_at, fingerprint, labels, faces, scaling and pvl_defaults.
std::string ModelDocumentToJson(const ModelDocument& doc, const ModelReport& report);

// Rebuilds the ModelDocument of a persisted document. `json` must be the document text;
// version/created_at/fingerprint are read from it. Errors: DataLoss naming the field when
// the document is not a model document.
Result<ModelDocument> ParseModelDocument(std::string json);

}  // namespace smiled::server

#endif  // SMILED_SERVER_MODEL_MODEL_JSON_H_
