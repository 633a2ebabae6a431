// The compact JSON rig form (DESIGN §5 "Rig formats"), read and written with nlohmann-json.
#include <cmath>
#include <string>
#include <unordered_map>

#include <nlohmann/json.hpp>

#include "smiled/rig_io.h"

namespace smiled {
namespace {

// ordered_json keeps the file's point order, so a rig written back reads identically.
using Json = nlohmann::ordered_json;

Status ReadVector3(const Json& value, const std::string& field, Eigen::Vector3d* out) {
  if (!value.is_array() || value.size() != 3) {
    return Status::InvalidArgument("must be an array of three numbers", field);
  }
  for (int i = 0; i < 3; ++i) {
    const Json& c = value[static_cast<std::size_t>(i)];
    if (!c.is_number()) return Status::InvalidArgument("must be an array of three numbers", field);
    const double v = c.get<double>();
    if (!std::isfinite(v)) return Status::InvalidArgument("must be finite", field);
    (*out)(i) = v;
  }
  return Status::Ok();
}

Status ReadString(const Json& object, const char* key, const std::string& field, bool required,
                  std::string* out) {
  const auto it = object.find(key);
  if (it == object.end()) {
    if (required) return Status::InvalidArgument("is required", field);
    return Status::Ok();
  }
  if (!it->is_string()) return Status::InvalidArgument("must be a string", field);
  *out = it->get<std::string>();
  if (out->size() > kMaxNameLength) {
    return Status::InvalidArgument("is longer than 256 characters", field);
  }
  return Status::Ok();
}

// Reads {"point": [dx,dy,dz], ...} into a 3×P matrix (missing points stay zero).
Status ReadDeltas(const Json& value, const std::unordered_map<std::string, int>& point_index,
                  const std::string& field, Eigen::Matrix3Xd* out) {
  if (!value.is_object()) return Status::InvalidArgument("must be an object", field);
  out->setZero(3, static_cast<Eigen::Index>(point_index.size()));
  for (const auto& [key, delta] : value.items()) {
    const std::string point_field = field + "." + key;
    const auto it = point_index.find(key);
    if (it == point_index.end()) {
      return Status::InvalidArgument("is not a control point of the rig", point_field);
    }
    Eigen::Vector3d d;
    if (Status s = ReadVector3(delta, point_field, &d); !s.ok()) return s;
    out->col(it->second) = d;
  }
  return Status::Ok();
}

Json Vector3Json(const Eigen::Vector3d& v) { return Json::array({v(0), v(1), v(2)}); }

Json DeltasJson(const Rig& rig, const Eigen::Matrix3Xd& deltas) {
  Json out = Json::object();
  for (std::size_t p = 0; p < rig.points.size(); ++p) {
    out[rig.points[p]] = Vector3Json(deltas.col(static_cast<Eigen::Index>(p)));
  }
  return out;
}

}  // namespace

Result<Rig> ParseCompactRig(std::string_view text) {
  const Json doc = Json::parse(text.begin(), text.end(), nullptr, /*allow_exceptions=*/false);
  if (doc.is_discarded()) return Unexpected(Status::InvalidArgument("the rig is not valid JSON"));
  if (!doc.is_object()) return Unexpected(Status::InvalidArgument("the rig must be a JSON object"));

  Rig rig;
  if (Status s = ReadString(doc, "name", "name", false, &rig.name); !s.ok()) return Unexpected(s);
  if (Status s = ReadString(doc, "units", "units", false, &rig.units); !s.ok()) {
    return Unexpected(s);
  }
  if (const auto up = doc.find("up"); up != doc.end() && !up->is_null()) {
    Eigen::Vector3d v;
    if (Status s = ReadVector3(*up, "up", &v); !s.ok()) return Unexpected(s);
    if (v.norm() == 0.0) return Unexpected(Status::InvalidArgument("must be non-zero", "up"));
    rig.up = v;
  }

  const auto points = doc.find("control_points");
  if (points == doc.end() || !points->is_object()) {
    return Unexpected(
        Status::InvalidArgument("must be an object of named points", "control_points"));
  }
  if (points->size() > kMaxRigPoints) {
    return Unexpected(Status::InvalidArgument("too many control points", "control_points"));
  }
  std::unordered_map<std::string, int> point_index;
  rig.neutral.resize(3, static_cast<Eigen::Index>(points->size()));
  for (const auto& [key, value] : points->items()) {
    const std::string field = "control_points." + key;
    Eigen::Vector3d p;
    if (Status s = ReadVector3(value, field, &p); !s.ok()) return Unexpected(s);
    const int index = static_cast<int>(rig.points.size());
    point_index.emplace(key, index);
    rig.points.push_back(key);
    rig.neutral.col(index) = p;
  }

  const auto shapes = doc.find("blendshapes");
  if (shapes == doc.end() || !shapes->is_array()) {
    return Unexpected(Status::InvalidArgument("must be an array", "blendshapes"));
  }
  if (shapes->size() > kMaxRigBlendshapes) {
    return Unexpected(Status::InvalidArgument("too many blendshapes", "blendshapes"));
  }
  rig.blendshapes.reserve(shapes->size());
  for (std::size_t b = 0; b < shapes->size(); ++b) {
    const Json& item = (*shapes)[b];
    const std::string field = "blendshapes[" + std::to_string(b) + "]";
    if (!item.is_object()) return Unexpected(Status::InvalidArgument("must be an object", field));
    Blendshape shape;
    if (Status s = ReadString(item, "name", field + ".name", true, &shape.name); !s.ok()) {
      return Unexpected(s);
    }
    if (Status s =
            ReadString(item, "source_name", field + ".source_name", false, &shape.source_name);
        !s.ok()) {
      return Unexpected(s);
    }
    if (shape.name.empty()) {
      return Unexpected(Status::InvalidArgument("must be a non-empty name", field + ".name"));
    }
    if (FindBlendshape(rig, shape.name) >= 0) {
      return Unexpected(Status::InvalidArgument("duplicate blendshape name '" + shape.name + "'",
                                                field + ".name"));
    }
    if (shape.source_name.empty()) shape.source_name = shape.name;
    const auto deltas = item.find("deltas");
    if (deltas == item.end())
      return Unexpected(Status::InvalidArgument("is required", field + ".deltas"));
    if (Status s = ReadDeltas(*deltas, point_index, field + ".deltas", &shape.deltas); !s.ok()) {
      return Unexpected(s);
    }
    rig.blendshapes.push_back(std::move(shape));
  }

  if (const auto correctives = doc.find("correctives");
      correctives != doc.end() && !correctives->is_null()) {
    if (!correctives->is_array()) {
      return Unexpected(Status::InvalidArgument("must be an array", "correctives"));
    }
    if (correctives->size() > kMaxRigCorrectives) {
      return Unexpected(Status::InvalidArgument("too many corrective shapes", "correctives"));
    }
    for (std::size_t c = 0; c < correctives->size(); ++c) {
      const Json& item = (*correctives)[c];
      const std::string field = "correctives[" + std::to_string(c) + "]";
      if (!item.is_object()) return Unexpected(Status::InvalidArgument("must be an object", field));
      CorrectiveShape corr;
      if (Status s = ReadString(item, "name", field + ".name", true, &corr.name); !s.ok()) {
        return Unexpected(s);
      }
      const auto pair = item.find("shapes");
      if (pair == item.end() || !pair->is_array() || pair->size() != 2 || !(*pair)[0].is_string() ||
          !(*pair)[1].is_string()) {
        return Unexpected(
            Status::InvalidArgument("must be an array of two blendshape names", field + ".shapes"));
      }
      corr.shape_a = FindBlendshape(rig, (*pair)[0].get<std::string>());
      corr.shape_b = FindBlendshape(rig, (*pair)[1].get<std::string>());
      if (corr.shape_a < 0 || corr.shape_b < 0) {
        return Unexpected(
            Status::InvalidArgument("names a blendshape the rig lacks", field + ".shapes"));
      }
      const auto deltas = item.find("deltas");
      if (deltas == item.end()) {
        return Unexpected(Status::InvalidArgument("is required", field + ".deltas"));
      }
      if (Status s = ReadDeltas(*deltas, point_index, field + ".deltas", &corr.deltas); !s.ok()) {
        return Unexpected(s);
      }
      rig.correctives.push_back(std::move(corr));
    }
  }

  if (Status s = ValidateRig(rig); !s.ok()) return Unexpected(s);
  return rig;
}

std::string WriteCompactRig(const Rig& rig) {
  Json doc = Json::object();
  if (!rig.name.empty()) doc["name"] = rig.name;
  if (!rig.units.empty()) doc["units"] = rig.units;
  if (rig.up.has_value()) doc["up"] = Vector3Json(*rig.up);
  doc["control_points"] = DeltasJson(rig, rig.neutral);
  Json shapes = Json::array();
  for (const Blendshape& shape : rig.blendshapes) {
    Json item = Json::object();
    item["name"] = shape.name;
    item["source_name"] = shape.source_name.empty() ? shape.name : shape.source_name;
    item["deltas"] = DeltasJson(rig, shape.deltas);
    shapes.push_back(std::move(item));
  }
  doc["blendshapes"] = std::move(shapes);
  if (!rig.correctives.empty()) {
    Json correctives = Json::array();
    for (const CorrectiveShape& corr : rig.correctives) {
      Json item = Json::object();
      item["name"] = corr.name;
      item["shapes"] = Json::array({rig.blendshapes[static_cast<std::size_t>(corr.shape_a)].name,
                                    rig.blendshapes[static_cast<std::size_t>(corr.shape_b)].name});
      item["deltas"] = DeltasJson(rig, corr.deltas);
      correctives.push_back(std::move(item));
    }
    doc["correctives"] = std::move(correctives);
  }
  // error_handler_t::replace: names are UTF-8 from the loaders, but never throw on output.
  return doc.dump(1, ' ', false, Json::error_handler_t::replace);
}

}  // namespace smiled
