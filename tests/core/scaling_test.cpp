// Tests of smiled/scaling.h (DESIGN §2: minmax default, zscore, none).
#include <catch2/catch.hpp>

#include <cstring>

#include "smiled/scaling.h"

using smiled::Scaling;
using smiled::ScalingMethod;

namespace {

Eigen::MatrixXd Stimuli() {
  Eigen::MatrixXd x(4, 3);
  x << -8, 0.34, 0.0,  //
      16, 0.52, 0.24,  //
      0, 0.40, 0.08,   //
      8, 0.46, 0.16;
  return x;
}

}  // namespace

TEST_CASE("scaling: minmax maps the stimulus box to [0,1] and back", "[scaling]") {
  auto s = Scaling::Fit(ScalingMethod::kMinMax, Stimuli());
  REQUIRE(s);
  const Eigen::MatrixXd f = s->ForwardRows(Stimuli());
  CHECK(f.minCoeff() == 0.0);
  CHECK(f.maxCoeff() == 1.0);
  CHECK(f(2, 0) == Approx(1.0 / 3.0));
  const Eigen::MatrixXd back = s->InverseRows(f);
  CHECK((back - Stimuli()).cwiseAbs().maxCoeff() < 1e-15);
  Eigen::VectorXd p(3);
  p << 4.0, 0.43, 0.12;
  CHECK((s->Inverse(s->Forward(p)) - p).cwiseAbs().maxCoeff() < 1e-15);
  CHECK(s->Forward(p)(0) == Approx(0.5));
}

TEST_CASE("scaling: rebuilt from persisted numbers maps bit for bit", "[scaling]") {
  for (ScalingMethod m : {ScalingMethod::kMinMax, ScalingMethod::kZScore, ScalingMethod::kNone}) {
    auto s = Scaling::Fit(m, Stimuli());
    REQUIRE(s);
    auto r = Scaling::FromParameters(m, s->lower, s->upper, s->mean, s->sd);
    REQUIRE(r);
    const Eigen::MatrixXd a = s->ForwardRows(Stimuli()), b = r->ForwardRows(Stimuli());
    CHECK(std::memcmp(a.data(), b.data(), sizeof(double) * static_cast<size_t>(a.size())) == 0);
    auto name = smiled::ParseScalingMethod(smiled::ScalingMethodName(m));
    REQUIRE(name);
    CHECK(*name == m);
  }
}

TEST_CASE("scaling: zscore has mean 0, population sd 1; none is the identity", "[scaling]") {
  auto z = Scaling::Fit(ScalingMethod::kZScore, Stimuli());
  REQUIRE(z);
  const Eigen::MatrixXd f = z->ForwardRows(Stimuli());
  for (int j = 0; j < 3; ++j) {
    CHECK(f.col(j).mean() == Approx(0.0).margin(1e-12));
    CHECK(std::sqrt(f.col(j).array().square().mean()) == Approx(1.0));
  }
  auto n = Scaling::Fit(ScalingMethod::kNone, Stimuli());
  REQUIRE(n);
  CHECK(n->ForwardRows(Stimuli()) == Stimuli());
}

TEST_CASE("scaling: degenerate axis and errors", "[scaling]") {
  Eigen::MatrixXd x = Stimuli();
  x.col(2).setConstant(0.1);
  auto s = Scaling::Fit(ScalingMethod::kMinMax, x);
  REQUIRE(s);
  CHECK(s->ForwardRows(x).col(2).cwiseAbs().maxCoeff() == 0.0);
  CHECK(s->divisor(2) == 1.0);

  CHECK_FALSE(Scaling::Fit(ScalingMethod::kMinMax, Eigen::MatrixXd(0, 3)));
  x(0, 0) = std::numeric_limits<double>::quiet_NaN();
  CHECK_FALSE(Scaling::Fit(ScalingMethod::kMinMax, x));
  Eigen::VectorXd lo(2), hi(2);
  lo << 0, 1;
  hi << 1, 0;
  auto bad = Scaling::FromParameters(ScalingMethod::kMinMax, lo, hi);
  REQUIRE_FALSE(bad);
  CHECK(bad.error().code() == smiled::StatusCode::kInvalidArgument);
  CHECK_FALSE(Scaling::FromParameters(ScalingMethod::kZScore, lo, lo));  // no mean/sd
  CHECK_FALSE(smiled::ParseScalingMethod("robust"));
}

// Regression (issue 14): a range wider than DBL_MAX scaled every point to NaN.
TEST_CASE("scaling: a range whose width overflows is refused", "[scaling]") {
  Eigen::MatrixXd pts(2, 1);
  pts << -1e308, 1e308;
  auto s = Scaling::Fit(ScalingMethod::kMinMax, pts);
  REQUIRE_FALSE(s);
  CHECK(s.error().field() == "scaling.upper");
  pts << 0.0, 1e155;  // wide, but the width is finite
  CHECK(Scaling::Fit(ScalingMethod::kNone, pts));
}
