// The rig model (DESIGN §5): validation and evaluation of X(w).
#include "smiled/rig.h"

#include <cmath>
#include <string>
#include <unordered_set>

namespace smiled {
namespace {

std::string Indexed(std::string_view base, std::size_t i) {
  return std::string(base) + "[" + std::to_string(i) + "]";
}

Status CheckName(std::string_view name, const std::string& field) {
  if (name.empty()) return Status::InvalidArgument("must be a non-empty name", field);
  if (NameLength(name) > kMaxNameLength) {
    return Status::InvalidArgument("is longer than 256 characters", field);
  }
  return Status::Ok();
}

}  // namespace

Status ValidateRig(const Rig& rig) {
  const std::size_t num_points = rig.points.size();
  if (num_points > kMaxRigPoints)
    return Status::InvalidArgument("too many control points", "points");
  if (rig.blendshapes.size() > kMaxRigBlendshapes) {
    return Status::InvalidArgument("too many blendshapes", "blendshapes");
  }
  if (rig.correctives.size() > kMaxRigCorrectives) {
    return Status::InvalidArgument("too many corrective shapes", "correctives");
  }
  if (static_cast<std::size_t>(rig.neutral.cols()) != num_points) {
    return Status::InvalidArgument("neutral has a column count other than the point count",
                                   "control_points");
  }
  std::unordered_set<std::string_view> seen;
  for (std::size_t i = 0; i < num_points; ++i) {
    const std::string field = "control_points." + rig.points[i];
    if (Status s = CheckName(rig.points[i], Indexed("points", i)); !s.ok()) return s;
    if (!seen.insert(rig.points[i]).second) {
      return Status::InvalidArgument("duplicate control point name", field);
    }
    if (!rig.neutral.col(static_cast<Eigen::Index>(i)).allFinite()) {
      return Status::InvalidArgument("must be finite", field);
    }
  }
  for (std::string_view required : kRequiredPoints) {
    if (!seen.contains(required)) {
      return Status::InvalidArgument("the required control point is missing",
                                     "control_points." + std::string(required));
    }
  }
  seen.clear();
  for (std::size_t b = 0; b < rig.blendshapes.size(); ++b) {
    const Blendshape& shape = rig.blendshapes[b];
    const std::string field = Indexed("blendshapes", b);
    if (Status s = CheckName(shape.name, field + ".name"); !s.ok()) return s;
    if (NameLength(shape.source_name) > kMaxNameLength) {
      return Status::InvalidArgument("is longer than 256 characters", field + ".source_name");
    }
    if (!seen.insert(shape.name).second) {
      return Status::InvalidArgument("duplicate blendshape name '" + shape.name + "'",
                                     field + ".name");
    }
    if (static_cast<std::size_t>(shape.deltas.cols()) != num_points) {
      return Status::InvalidArgument("deltas must have one column per control point",
                                     field + ".deltas");
    }
    if (!shape.deltas.allFinite())
      return Status::InvalidArgument("must be finite", field + ".deltas");
  }
  seen.clear();
  const int num_shapes = static_cast<int>(rig.blendshapes.size());
  for (std::size_t c = 0; c < rig.correctives.size(); ++c) {
    const CorrectiveShape& corr = rig.correctives[c];
    const std::string field = Indexed("correctives", c);
    if (Status s = CheckName(corr.name, field + ".name"); !s.ok()) return s;
    if (!seen.insert(corr.name).second) {
      return Status::InvalidArgument("duplicate corrective name '" + corr.name + "'",
                                     field + ".name");
    }
    if (corr.shape_a < 0 || corr.shape_a >= num_shapes || corr.shape_b < 0 ||
        corr.shape_b >= num_shapes) {
      return Status::InvalidArgument("names a blendshape the rig lacks", field + ".shapes");
    }
    if (corr.shape_a == corr.shape_b) {
      return Status::InvalidArgument("must combine two different blendshapes", field + ".shapes");
    }
    if (static_cast<std::size_t>(corr.deltas.cols()) != num_points) {
      return Status::InvalidArgument("deltas must have one column per control point",
                                     field + ".deltas");
    }
    if (!corr.deltas.allFinite())
      return Status::InvalidArgument("must be finite", field + ".deltas");
  }
  if (rig.up.has_value()) {
    if (!rig.up->allFinite() || rig.up->norm() == 0.0) {
      return Status::InvalidArgument("must be a finite non-zero vector", "up");
    }
  }
  return Status::Ok();
}

Eigen::Vector3d RigUpAxis(const Rig& rig) {
  return rig.up.has_value() ? *rig.up : Eigen::Vector3d::UnitY();
}

int FindBlendshape(const Rig& rig, std::string_view name) {
  for (std::size_t i = 0; i < rig.blendshapes.size(); ++i) {
    if (rig.blendshapes[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

int FindControlPoint(const Rig& rig, std::string_view name) {
  for (std::size_t i = 0; i < rig.points.size(); ++i) {
    if (rig.points[i] == name) return static_cast<int>(i);
  }
  return -1;
}

Result<Eigen::Matrix3Xd> EvaluateRigPoints(const Rig& rig, const Eigen::VectorXd& weights) {
  if (weights.size() != static_cast<Eigen::Index>(rig.blendshapes.size())) {
    return Unexpected(Status::InvalidArgument("expected one weight per blendshape", "weights"));
  }
  if (!weights.allFinite()) return Unexpected(Status::InvalidArgument("must be finite", "weights"));
  Eigen::Matrix3Xd x = rig.neutral;
  for (std::size_t b = 0; b < rig.blendshapes.size(); ++b) {
    const double w = weights(static_cast<Eigen::Index>(b));
    if (w != 0.0 && rig.blendshapes[b].deltas.cols() == x.cols()) {
      x += w * rig.blendshapes[b].deltas;
    }
  }
  for (const CorrectiveShape& corr : rig.correctives) {
    if (corr.shape_a < 0 || corr.shape_b < 0 || corr.shape_a >= weights.size() ||
        corr.shape_b >= weights.size() || corr.deltas.cols() != x.cols()) {
      continue;
    }
    const double w = weights(corr.shape_a) * weights(corr.shape_b);
    if (w != 0.0) x += w * corr.deltas;
  }
  return x;
}

Result<FeatureVector> RigFeatures(const Rig& rig, const Eigen::VectorXd& weights) {
  int index[5];
  for (int i = 0; i < 5; ++i) {
    index[i] = FindControlPoint(rig, kRequiredPoints[i]);
    if (index[i] < 0) {
      return Unexpected(
          Status::InvalidArgument("the required control point is missing",
                                  "control_points." + std::string(kRequiredPoints[i])));
    }
  }
  Result<Eigen::Matrix3Xd> x = EvaluateRigPoints(rig, weights);
  if (!x) return Unexpected(x.error());
  FeaturePoints p;
  p.upper_lip = x->col(index[0]);
  p.lower_lip = x->col(index[1]);
  p.mouth_corner = x->col(index[2]);
  p.pupil_left = x->col(index[3]);
  p.pupil_right = x->col(index[4]);
  return ComputeFeatures(p, RigUpAxis(rig));
}

bool HasRightCorner(const Rig& rig) { return FindControlPoint(rig, kMouthCornerRight) >= 0; }

Result<FeatureVector> RigRightFeatures(const Rig& rig, const Eigen::VectorXd& weights) {
  const int right = FindControlPoint(rig, kMouthCornerRight);
  if (right < 0) {
    return Unexpected(Status::NotFound("the rig has no right mouth corner",
                                       "control_points." + std::string(kMouthCornerRight)));
  }
  int index[5];
  for (int i = 0; i < 5; ++i) {
    index[i] = FindControlPoint(rig, kRequiredPoints[i]);
    if (index[i] < 0) {
      return Unexpected(
          Status::InvalidArgument("the required control point is missing",
                                  "control_points." + std::string(kRequiredPoints[i])));
    }
  }
  Result<Eigen::Matrix3Xd> x = EvaluateRigPoints(rig, weights);
  if (!x) return Unexpected(x.error());
  FeaturePoints p;
  p.upper_lip = x->col(index[0]);
  p.lower_lip = x->col(index[1]);
  p.mouth_corner = x->col(right);
  p.pupil_left = x->col(index[3]);
  p.pupil_right = x->col(index[4]);
  return ComputeSideFeatures(p, MouthSide::kRight, RigUpAxis(rig));
}

Result<Eigen::VectorXd> WeightsFromNames(const Rig& rig,
                                         std::span<const std::pair<std::string, double>> named) {
  Eigen::VectorXd w = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(rig.blendshapes.size()));
  for (const auto& [name, value] : named) {
    const int b = FindBlendshape(rig, name);
    if (b < 0)
      return Unexpected(Status::NotFound("the rig has no such blendshape", "weights." + name));
    if (!std::isfinite(value))
      return Unexpected(Status::InvalidArgument("must be finite", "weights." + name));
    w(b) = value;
  }
  return w;
}

std::string CanonicalBlendshapeName(std::string_view source_name) {
  if (source_name.size() > 2) {
    const std::string_view stem = source_name.substr(0, source_name.size() - 2);
    const std::string_view suffix = source_name.substr(source_name.size() - 2);
    if (suffix == "_L") return std::string(stem) + "Left";
    if (suffix == "_R") return std::string(stem) + "Right";
  }
  return std::string(source_name);
}

}  // namespace smiled
