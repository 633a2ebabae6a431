// server/model/model_json.h — the persisted/served model document (GET /v1/model,
// GET /v1/model/versions/{v}) and its parse back into a ModelDocument.
//
// The document is the DESIGN §6 shape plus what a replica needs to rebuild the model with
// nothing else (DESIGN §10): "training_set" (the used faces' ids, features, means, bins),
// "scaling" (method and the numbers of the map) and "pvl.defaults" (m, n, t, r or "auto").
#ifndef SMILED_SERVER_MODEL_MODEL_JSON_H_
#define SMILED_SERVER_MODEL_MODEL_JSON_H_

#include <array>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "server/model/model.h"
#include "smiled/status.h"

namespace smiled::server {

// {"lip_corner_angle": a, "lip_corner_extension": e, "dental_show": d}
nlohmann::json FeaturesToJson(const double features[3]);
// Reads the three features from `j` (an object); errors name `field` + ".name".
Status FeaturesFromJson(const nlohmann::json& j, const std::string& field, double out[3]);

// "scaling": {"method","lower":{features},"upper":{features}[,"mean","sd"]}
nlohmann::json ScalingToJson(const Scaling& scaling);
Result<Scaling> ScalingFromJson(const nlohmann::json& j);

// 16 hex digits of FNV-1a 64 of `text`: stable across builds, platforms and restarts
// (unlike std::hash), for fingerprints and ETags.
std::string StableHash(std::string_view text);

// Rebuilds the ModelDocument of a persisted document. `json` must be the document text;
// version/created_at/fingerprint are read from it. Errors: DataLoss naming the field when
// the document is not a model document.
Result<ModelDocument> ParseModelDocument(std::string json);

}  // namespace smiled::server

#endif  // SMILED_SERVER_MODEL_MODEL_JSON_H_
