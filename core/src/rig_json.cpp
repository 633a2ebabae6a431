// The compact JSON rig form (DESIGN §5 "Rig formats"), read and written with nlohmann-json.
#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <string>
#include <string_view>
#include <unordered_map>

#include <nlohmann/json.hpp>

#include "smiled/rig_io.h"

namespace smiled {
namespace {

// ordered_json keeps the file's point order, so a rig written back reads identically.
// The readers are templates so that an nlohmann::json value (a request body) is read as
// it is, without serialising it again.
using Json = nlohmann::ordered_json;

template <typename J>
Status ReadVector3(const J& value, const std::string& field, Eigen::Vector3d* out) {
  if (!value.is_array() || value.size() != 3) {
    return Status::InvalidArgument("must be an array of three numbers", field);
  }
  for (int i = 0; i < 3; ++i) {
    const J& c = value[static_cast<std::size_t>(i)];
    if (!c.is_number()) return Status::InvalidArgument("must be an array of three numbers", field);
    const double v = c.template get<double>();
    if (!std::isfinite(v)) return Status::InvalidArgument("must be finite", field);
    (*out)(i) = v;
  }
  return Status::Ok();
}

template <typename J>
Status ReadString(const J& object, const char* key, const std::string& field, bool required,
                  std::string* out, std::size_t max_length = kMaxNameLength) {
  const auto it = object.find(key);
  if (it == object.end()) {
    if (required) return Status::InvalidArgument("is required", field);
    return Status::Ok();
  }
  if (!it->is_string()) return Status::InvalidArgument("must be a string", field);
  *out = it->template get<std::string>();
  if (NameLength(*out) > max_length) {
    return Status::InvalidArgument("is longer than " + std::to_string(max_length) + " characters",
                                   field);
  }
  return Status::Ok();
}

// Reads {"point": [dx,dy,dz], ...} into a 3×P matrix (missing points stay zero).
template <typename J>
Status ReadDeltas(const J& value, const std::unordered_map<std::string, int>& point_index,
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

// The unknown-field rule of CompactRigOptions::reject_unknown_fields.
template <typename J>
Status CheckKnown(const J& object, const std::string& prefix,
                  std::initializer_list<std::string_view> known) {
  for (auto it = object.begin(); it != object.end(); ++it) {
    if (std::find(known.begin(), known.end(), it.key()) == known.end()) {
      return Status::InvalidArgument("is not a known field",
                                     prefix.empty() ? it.key() : prefix + "." + it.key());
    }
  }
  return Status::Ok();
}

// The header fields: name, units, up.
template <typename J>
Status ReadHeader(const J& doc, const CompactRigOptions& options, Rig* rig) {
  if (options.reject_unknown_fields) {
    if (Status s =
            CheckKnown(doc, "",
                       {"name", "units", "frame", "source", "description", "control_point_note",
                        "up", "control_points", "blendshapes", "correctives"});
        !s.ok()) {
      return s;
    }
  }
  if (const auto name = doc.find("name"); name != doc.end()) {
    if (!name->is_string() ||
        NameLength(name->template get_ref<const std::string&>()) < options.min_name_length ||
        NameLength(name->template get_ref<const std::string&>()) > options.max_name_length) {
      return Status::InvalidArgument("must be a string of " +
                                         std::to_string(options.min_name_length) + ".." +
                                         std::to_string(options.max_name_length) + " characters",
                                     "name");
    }
    rig->name = name->template get<std::string>();
  }
  if (Status s = ReadString(doc, "units", "units", false, &rig->units); !s.ok()) return s;
  if (const auto up = doc.find("up"); up != doc.end() && !up->is_null()) {
    Eigen::Vector3d v;
    if (Status s = ReadVector3(*up, "up", &v); !s.ok()) return s;
    if (v.norm() == 0.0) return Status::InvalidArgument("must be non-zero", "up");
    rig->up = v;
  }
  return Status::Ok();
}

template <typename J>
Status ReadPoints(const J& doc, Rig* rig, std::unordered_map<std::string, int>* point_index) {
  const auto points = doc.find("control_points");
  if (points == doc.end() || !points->is_object()) {
    return Status::InvalidArgument("must be an object of named points", "control_points");
  }
  if (points->size() > kMaxRigPoints) {
    return Status::InvalidArgument("too many control points", "control_points");
  }
  rig->neutral.resize(3, static_cast<Eigen::Index>(points->size()));
  for (auto it = points->begin(); it != points->end(); ++it) {
    const std::string field = "control_points." + it.key();
    Eigen::Vector3d p;
    if (Status s = ReadVector3(it.value(), field, &p); !s.ok()) return s;
    const int index = static_cast<int>(rig->points.size());
    point_index->emplace(it.key(), index);
    rig->points.push_back(it.key());
    rig->neutral.col(index) = p;
  }
  return Status::Ok();
}

template <typename J>
Status ReadBlendshapes(const J& doc, const CompactRigOptions& options,
                       const std::unordered_map<std::string, int>& point_index, Rig* rig) {
  const auto shapes = doc.find("blendshapes");
  if (shapes == doc.end()) return Status::InvalidArgument("is required", "blendshapes");
  if (!shapes->is_array() || shapes->size() < options.min_blendshapes ||
      shapes->size() > options.max_blendshapes) {
    return Status::InvalidArgument("must be an array of " +
                                       std::to_string(options.min_blendshapes) + ".." +
                                       std::to_string(options.max_blendshapes) + " blendshapes",
                                   "blendshapes");
  }
  rig->blendshapes.reserve(shapes->size());
  for (std::size_t b = 0; b < shapes->size(); ++b) {
    const J& item = (*shapes)[b];
    const std::string field = "blendshapes[" + std::to_string(b) + "]";
    if (!item.is_object()) return Status::InvalidArgument("must be an object", field);
    if (options.reject_unknown_fields) {
      if (Status s = CheckKnown(item, field, {"name", "source_name", "deltas"}); !s.ok()) return s;
    }
    Blendshape shape;
    if (Status s = ReadString(item, "name", field + ".name", true, &shape.name,
                              options.max_blendshape_name_length);
        !s.ok()) {
      return s;
    }
    if (Status s =
            ReadString(item, "source_name", field + ".source_name", false, &shape.source_name);
        !s.ok()) {
      return s;
    }
    if (shape.name.empty())
      return Status::InvalidArgument("must be a non-empty name", field + ".name");
    if (FindBlendshape(*rig, shape.name) >= 0) {
      return Status::InvalidArgument("duplicate blendshape name '" + shape.name + "'",
                                     field + ".name");
    }
    if (shape.source_name.empty()) shape.source_name = shape.name;
    const auto deltas = item.find("deltas");
    if (deltas == item.end()) return Status::InvalidArgument("is required", field + ".deltas");
    if (Status s = ReadDeltas(*deltas, point_index, field + ".deltas", &shape.deltas); !s.ok()) {
      return s;
    }
    rig->blendshapes.push_back(std::move(shape));
  }
  return Status::Ok();
}

template <typename J>
Status ReadCorrectives(const J& doc, const CompactRigOptions& options,
                       const std::unordered_map<std::string, int>& point_index, Rig* rig) {
  const auto correctives = doc.find("correctives");
  if (correctives == doc.end() || correctives->is_null()) return Status::Ok();
  if (!correctives->is_array()) return Status::InvalidArgument("must be an array", "correctives");
  if (correctives->size() > kMaxRigCorrectives) {
    return Status::InvalidArgument("too many corrective shapes", "correctives");
  }
  for (std::size_t c = 0; c < correctives->size(); ++c) {
    const J& item = (*correctives)[c];
    const std::string field = "correctives[" + std::to_string(c) + "]";
    if (!item.is_object()) return Status::InvalidArgument("must be an object", field);
    if (options.reject_unknown_fields) {
      if (Status s = CheckKnown(item, field, {"name", "shapes", "deltas"}); !s.ok()) return s;
    }
    CorrectiveShape corr;
    if (Status s = ReadString(item, "name", field + ".name", true, &corr.name); !s.ok()) return s;
    const auto pair = item.find("shapes");
    if (pair == item.end() || !pair->is_array() || pair->size() != 2 || !(*pair)[0].is_string() ||
        !(*pair)[1].is_string()) {
      return Status::InvalidArgument("must be an array of two blendshape names", field + ".shapes");
    }
    corr.shape_a = FindBlendshape(*rig, (*pair)[0].template get<std::string>());
    corr.shape_b = FindBlendshape(*rig, (*pair)[1].template get<std::string>());
    if (corr.shape_a < 0 || corr.shape_b < 0) {
      return Status::InvalidArgument("names a blendshape the rig lacks", field + ".shapes");
    }
    const auto deltas = item.find("deltas");
    if (deltas == item.end()) return Status::InvalidArgument("is required", field + ".deltas");
    if (Status s = ReadDeltas(*deltas, point_index, field + ".deltas", &corr.deltas); !s.ok()) {
      return s;
    }
    rig->correctives.push_back(std::move(corr));
  }
  return Status::Ok();
}

template <typename J>
Result<Rig> ParseDocument(const J& doc, const CompactRigOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return Unexpected(s);
  if (!doc.is_object()) return Unexpected(Status::InvalidArgument("the rig must be a JSON object"));
  Rig rig;
  std::unordered_map<std::string, int> point_index;
  if (Status s = ReadHeader(doc, options, &rig); !s.ok()) return Unexpected(s);
  if (Status s = ReadPoints(doc, &rig, &point_index); !s.ok()) return Unexpected(s);
  if (Status s = ReadBlendshapes(doc, options, point_index, &rig); !s.ok()) return Unexpected(s);
  if (Status s = ReadCorrectives(doc, options, point_index, &rig); !s.ok()) return Unexpected(s);
  if (Status s = ValidateRig(rig); !s.ok()) return Unexpected(s);
  return rig;
}

}  // namespace

Status CompactRigOptions::Validate() const {
  if (min_name_length > max_name_length || max_name_length > kMaxNameLength) {
    return Status::InvalidArgument("needs min_name_length <= max_name_length <= 256",
                                   "max_name_length");
  }
  if (max_blendshape_name_length < 1 || max_blendshape_name_length > kMaxNameLength) {
    return Status::InvalidArgument("must be in [1, 256]", "max_blendshape_name_length");
  }
  if (min_blendshapes > max_blendshapes || max_blendshapes > kMaxRigBlendshapes) {
    return Status::InvalidArgument("needs min_blendshapes <= max_blendshapes <= 4096",
                                   "max_blendshapes");
  }
  return Status::Ok();
}

Result<Rig> ParseCompactRig(std::string_view text, const CompactRigOptions& options) {
  const Json doc = Json::parse(text.begin(), text.end(), nullptr, /*allow_exceptions=*/false);
  if (doc.is_discarded()) return Unexpected(Status::InvalidArgument("the rig is not valid JSON"));
  return ParseDocument(doc, options);
}

Result<Rig> CompactRigFromJson(const nlohmann::json& doc, const CompactRigOptions& options) {
  return ParseDocument(doc, options);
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
