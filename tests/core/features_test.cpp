// Tests of the facial-space features (DESIGN §2) and their analytic Jacobian.
#include <cmath>
#include <numbers>

#include <Eigen/Geometry>
#include <catch2/catch.hpp>

#include "smiled/features.h"
#include "smiled/random.h"

namespace smiled {
namespace {

FeaturePoints SimpleFace() {
  FeaturePoints p;
  p.pupil_left = {3.0, 3.0, 0.0};
  p.pupil_right = {-3.0, 3.0, 0.0};
  p.upper_lip = {0.0, -4.0, 1.0};
  p.lower_lip = {0.0, -4.6, 1.0};
  p.mouth_corner = {2.0, -3.3, 0.0};  // M = (0, -4.3): v = (2, 1)
  return p;
}

Eigen::Matrix<double, 15, 1> Stack(const FeaturePoints& p) {
  Eigen::Matrix<double, 15, 1> x;
  x << p.upper_lip, p.lower_lip, p.mouth_corner, p.pupil_left, p.pupil_right;
  return x;
}

FeaturePoints Unstack(const Eigen::Matrix<double, 15, 1>& x) {
  FeaturePoints p;
  p.upper_lip = x.segment<3>(0);
  p.lower_lip = x.segment<3>(3);
  p.mouth_corner = x.segment<3>(6);
  p.pupil_left = x.segment<3>(9);
  p.pupil_right = x.segment<3>(12);
  return p;
}

TEST_CASE("features: closed-form values on a frontal face", "[features]") {
  const FeaturePoints p = SimpleFace();
  Result<FeatureVector> f = ComputeFeatures(p);
  REQUIRE(f.has_value());
  CHECK((*f)(kLipCornerAngle) == Approx(std::atan2(1.0, 2.0) * 180.0 / std::numbers::pi));
  CHECK((*f)(kLipCornerExtension) == Approx(std::sqrt(5.0) / 6.0));
  CHECK((*f)(kDentalShow) == Approx(0.6 / 6.0));
}

TEST_CASE("features: invariant to rotation, translation and scale when up moves along",
          "[features]") {
  const FeaturePoints p = SimpleFace();
  const FeatureVector f = *ComputeFeatures(p);
  const Eigen::Matrix3d r =
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.3, -1.0, 0.4).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(10.0, -3.0, 2.5);
  const double s = 0.037;
  FeaturePoints q;
  q.upper_lip = s * r * p.upper_lip + t;
  q.lower_lip = s * r * p.lower_lip + t;
  q.mouth_corner = s * r * p.mouth_corner + t;
  q.pupil_left = s * r * p.pupil_left + t;
  q.pupil_right = s * r * p.pupil_right + t;
  Result<FeatureVector> g = ComputeFeatures(q, r * Eigen::Vector3d::UnitY() * 5.0);
  REQUIRE(g.has_value());
  CHECK((*g - f).cwiseAbs().maxCoeff() < 1e-12);
  // Depth (the z coordinate) does not count: features are measured in the frontal plane.
  q = p;
  q.mouth_corner.z() += 3.0;
  q.upper_lip.z() -= 1.0;
  CHECK((*ComputeFeatures(q) - f).cwiseAbs().maxCoeff() < 1e-12);
}

TEST_CASE("features: analytic Jacobian equals central finite differences", "[features]") {
  Rng rng = MakeRng(7);
  for (int trial = 0; trial < 200; ++trial) {
    FeaturePoints p = SimpleFace();
    Eigen::Matrix<double, 15, 1> x = Stack(p);
    for (int i = 0; i < 15; ++i) x(i) += UniformReal(rng, -0.8, 0.8);
    const Eigen::Vector3d up(UniformReal(rng, -0.3, 0.3), 1.0, UniformReal(rng, -0.3, 0.3));
    p = Unstack(x);
    FeatureVector f;
    FeatureJacobian jac;
    if (EvaluateFeatures(p, up, &f, &jac) != FeatureError::kOk) continue;
    FeatureJacobian numeric;
    const double h = 1e-6;
    for (int i = 0; i < 15; ++i) {
      Eigen::Matrix<double, 15, 1> xp = x, xm = x;
      xp(i) += h;
      xm(i) -= h;
      FeatureVector fp, fm;
      REQUIRE(EvaluateFeatures(Unstack(xp), up, &fp, nullptr) == FeatureError::kOk);
      REQUIRE(EvaluateFeatures(Unstack(xm), up, &fm, nullptr) == FeatureError::kOk);
      numeric.col(i) = (fp - fm) / (2 * h);
    }
    for (int row = 0; row < 3; ++row) {
      const double tol = 1e-6 * (1.0 + numeric.row(row).cwiseAbs().maxCoeff());
      INFO("trial " << trial << " feature " << row << "\nanalytic " << jac.row(row) << "\nnumeric  "
                    << numeric.row(row));
      CHECK((jac.row(row) - numeric.row(row)).cwiseAbs().maxCoeff() < tol);
    }
  }
}

TEST_CASE("features: degenerate geometry is a clear error", "[features]") {
  FeatureVector f;
  SECTION("pupils coincide") {
    FeaturePoints p = SimpleFace();
    p.pupil_right = p.pupil_left;
    CHECK(EvaluateFeatures(p, Eigen::Vector3d::UnitY(), &f, nullptr) == FeatureError::kZeroIpd);
    Result<FeatureVector> r = ComputeFeatures(p);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code() == StatusCode::kInvalidArgument);
    CHECK_THAT(r.error().message(), Catch::Contains("IPD"));
  }
  SECTION("up parallel to the pupil line") {
    CHECK(EvaluateFeatures(SimpleFace(), Eigen::Vector3d::UnitX(), &f, nullptr) ==
          FeatureError::kUpAlongPupilLine);
    CHECK_FALSE(ComputeFeatures(SimpleFace(), -2.0 * Eigen::Vector3d::UnitX()).has_value());
  }
  SECTION("zero up") {
    CHECK(EvaluateFeatures(SimpleFace(), Eigen::Vector3d::Zero(), &f, nullptr) ==
          FeatureError::kZeroUp);
  }
  SECTION("corner at the mouth centre (in the frontal plane)") {
    FeaturePoints p = SimpleFace();
    p.mouth_corner = 0.5 * (p.upper_lip + p.lower_lip) + Eigen::Vector3d(0, 0, 2.0);
    CHECK(EvaluateFeatures(p, Eigen::Vector3d::UnitY(), &f, nullptr) ==
          FeatureError::kCornerAtMouthCentre);
    CHECK_THAT(ComputeFeatures(p).error().message(), Catch::Contains("mouth centre"));
  }
  SECTION("non-finite") {
    FeaturePoints p = SimpleFace();
    p.upper_lip.x() = std::numeric_limits<double>::quiet_NaN();
    CHECK(EvaluateFeatures(p, Eigen::Vector3d::UnitY(), &f, nullptr) == FeatureError::kNonFinite);
  }
}

TEST_CASE("features: closed lips give zero dental show and a zero subgradient", "[features]") {
  FeaturePoints p = SimpleFace();
  p.lower_lip = p.upper_lip;
  FeatureVector f;
  FeatureJacobian jac;
  REQUIRE(EvaluateFeatures(p, Eigen::Vector3d::UnitY(), &f, &jac) == FeatureError::kOk);
  CHECK(f(kDentalShow) == 0.0);
  CHECK(jac.row(kDentalShow).isZero());
  CHECK(jac.allFinite());
}

}  // namespace
}  // namespace smiled

namespace smiled {
namespace {

// issue 20: the right corner, mirrored across the sagittal plane.
FeaturePoints RightCornerFace() {
  FeaturePoints p = SimpleFace();
  p.mouth_corner = {-2.0, -3.3, 0.0};  // the mirror image of SimpleFace's left corner
  return p;
}

TEST_CASE("features: the right corner reads mirrored (issue 20)", "[features]") {
  const FeatureVector left = *ComputeFeatures(SimpleFace());
  const FeatureVector right = *ComputeSideFeatures(RightCornerFace(), MouthSide::kRight);
  CHECK(right(kLipCornerAngle) == Approx(left(kLipCornerAngle)).margin(1e-12));
  CHECK(right(kLipCornerExtension) == Approx(left(kLipCornerExtension)).margin(1e-12));
  CHECK(right(kDentalShow) == Approx(left(kDentalShow)).margin(1e-12));
  // Not the unmirrored reading: measured as a left corner it points the other way.
  const FeatureVector unmirrored = *ComputeFeatures(RightCornerFace());
  CHECK(unmirrored(kLipCornerAngle) == Approx(180.0 - left(kLipCornerAngle)).margin(1e-9));
  // A lowered right corner lowers the right angle only.
  FeaturePoints low = RightCornerFace();
  low.mouth_corner.y() -= 0.5;
  CHECK((*ComputeSideFeatures(low, MouthSide::kRight))(kLipCornerAngle) < left(kLipCornerAngle));
  CHECK(*ComputeSideFeatures(SimpleFace(), MouthSide::kLeft) == left);
}

TEST_CASE("features: right-corner Jacobian equals central finite differences (issue 20)",
          "[features]") {
  Rng rng = MakeRng(11);
  int checked = 0;
  for (int trial = 0; trial < 200; ++trial) {
    Eigen::Matrix<double, 15, 1> x = Stack(RightCornerFace());
    for (int i = 0; i < 15; ++i) x(i) += UniformReal(rng, -0.8, 0.8);
    const Eigen::Vector3d up(UniformReal(rng, -0.3, 0.3), 1.0, UniformReal(rng, -0.3, 0.3));
    FeatureVector f;
    FeatureJacobian jac;
    if (EvaluateSideFeatures(Unstack(x), MouthSide::kRight, up, &f, &jac) != FeatureError::kOk) {
      continue;
    }
    ++checked;
    FeatureJacobian numeric;
    const double h = 1e-6;
    for (int i = 0; i < 15; ++i) {
      Eigen::Matrix<double, 15, 1> xp = x, xm = x;
      xp(i) += h;
      xm(i) -= h;
      FeatureVector fp, fm;
      REQUIRE(EvaluateSideFeatures(Unstack(xp), MouthSide::kRight, up, &fp, nullptr) ==
              FeatureError::kOk);
      REQUIRE(EvaluateSideFeatures(Unstack(xm), MouthSide::kRight, up, &fm, nullptr) ==
              FeatureError::kOk);
      numeric.col(i) = (fp - fm) / (2 * h);
    }
    for (int row = 0; row < 3; ++row) {
      const double tol = 1e-6 * (1.0 + numeric.row(row).cwiseAbs().maxCoeff());
      INFO("trial " << trial << " feature " << row << "\nanalytic " << jac.row(row) << "\nnumeric  "
                    << numeric.row(row));
      CHECK((jac.row(row) - numeric.row(row)).cwiseAbs().maxCoeff() < tol);
    }
  }
  CHECK(checked > 150);
}

}  // namespace
}  // namespace smiled
