// Tests of smiled/pvl.h: Algorithm 1 of the report as DESIGN §4 states it, against a
// brute-force oracle written independently of the k-d tree.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <string>
#include <vector>

#include "smiled/pvl.h"
#include "smiled/random.h"
#include "sweep_fixture.h"

using namespace smiled;
using smiled::test::Sweep;

namespace {

PvlDataset FromScaled(const std::vector<std::vector<double>>& pts, const std::vector<int>& labels,
                      int levels) {
  const int dim = static_cast<int>(pts.front().size());
  PvlDataset ds;
  ds.features.resize(static_cast<Eigen::Index>(pts.size()), dim);
  for (size_t i = 0; i < pts.size(); ++i) {
    for (int k = 0; k < dim; ++k)
      ds.features(static_cast<Eigen::Index>(i), k) = pts[i][static_cast<size_t>(k)];
    char id[24];
    std::snprintf(id, sizeof id, "p%06zu", i);
    ds.ids.push_back(id);
  }
  ds.labels = labels;
  ds.num_levels = levels;
  ds.scaling = *Scaling::FromParameters(ScalingMethod::kNone, Eigen::VectorXd::Zero(dim),
                                        Eigen::VectorXd::Ones(dim));
  return ds;
}

// Brute force Algorithm 1, from scratch: margins by a full scan, sort, keep, scan.
struct Oracle {
  int dim;
  std::vector<std::vector<double>> voters;
  std::vector<bool> positive;
  std::vector<std::string> kept;
  double r;
  int n;
  double t;

  Oracle(const PvlData& data, int level, int m, double r_, int n_, double t_)
      : dim(data.dim()), r(r_), n(n_), t(t_) {
    std::vector<int> pos, neg;
    for (int i = 0; i < data.size(); ++i) (data.label(i) == level ? pos : neg).push_back(i);
    std::vector<std::pair<double, std::string>> ranked;
    std::vector<int> pos_sorted;
    for (int i : pos) {
      double best = std::numeric_limits<double>::infinity();
      for (int j : neg)
        best = std::min(best, PvlDistance(data.scaled_point(i), data.scaled_point(j), dim));
      ranked.emplace_back(best, data.id(i));
    }
    std::vector<size_t> idx(pos.size());
    std::iota(idx.begin(), idx.end(), size_t{0});
    std::sort(idx.begin(), idx.end(), [&](size_t a, size_t b) {
      if (ranked[a].first != ranked[b].first) return ranked[a].first > ranked[b].first;
      return ranked[a].second < ranked[b].second;
    });
    for (size_t j = 0; j < idx.size() && j < static_cast<size_t>(m); ++j) {
      const int f = pos[idx[j]];
      kept.push_back(data.id(f));
      voters.emplace_back(data.scaled_point(f), data.scaled_point(f) + dim);
      positive.push_back(true);
    }
    for (int f : neg) {
      voters.emplace_back(data.scaled_point(f), data.scaled_point(f) + dim);
      positive.push_back(false);
    }
  }

  PvlPrediction Predict(const double* x) const {
    PvlPrediction p;
    for (size_t i = 0; i < voters.size(); ++i) {
      if (PvlDistance(x, voters[i].data(), dim) < r) {
        ++p.witnesses;
        p.votes += positive[i] ? 1 : 0;
      }
    }
    p.positive = p.witnesses >= n && static_cast<double>(p.votes) / p.witnesses >= t;
    return p;
  }
};

}  // namespace

TEST_CASE("pvl: r = auto on the default sweep is 1.05 x 0.4714 = 0.4950", "[pvl]") {
  auto data = PvlData::Create(Sweep());
  REQUIRE(data);
  auto r = data->AutoRadius(6);
  REQUIRE(r);
  CHECK(*r == Approx(1.05 * std::sqrt(2.0) / 3.0).epsilon(1e-12));
  CHECK(std::round(*r * 1e4) / 1e4 == Approx(0.4950).epsilon(1e-12));
  auto clf = PvlClassifier::Train(*data, 3, PvlOptions{});
  REQUIRE(clf);
  CHECK(clf->params().r == *r);
  CHECK(clf->params().r_auto);
  CHECK(clf->params().m == 8);
  CHECK(clf->params().n == 6);
  CHECK(clf->params().t == 0.3);
  CHECK(clf->report().positives.size() == 16);
  CHECK(clf->report().kept.size() == 8);
  CHECK(clf->report().ranked.size() == 16);
  CHECK(std::is_sorted(clf->report().margins.rbegin(), clf->report().margins.rend()));
  CHECK(clf->num_voters() == 8 + 48);
}

TEST_CASE("pvl: k-d tree classifier agrees with a brute-force oracle", "[pvl]") {
  Rng rng = MakeRng(20240601, 1);
  const int sizes[] = {1, 2, 3, 7, 40, 300, 5000};
  int checked = 0;
  for (int size : sizes) {
    for (int dim = 1; dim <= 6; ++dim) {
      const int levels = 1 + static_cast<int>(UniformIndex(rng, 3));
      // Coordinates on a dyadic grid (exact arithmetic) with many duplicates.
      std::vector<std::vector<double>> pts;
      std::vector<int> labels;
      const double grid = size > 1000 ? 64.0 : 8.0;
      for (int i = 0; i < size; ++i) {
        if (i > 0 && UniformIndex(rng, 5) == 0) {
          pts.push_back(pts[UniformIndex(rng, pts.size())]);  // duplicate point
        } else {
          std::vector<double> p(static_cast<size_t>(dim));
          for (double& v : p)
            v = static_cast<double>(UniformIndex(rng, 9 * static_cast<uint64_t>(grid))) / grid;
          pts.push_back(p);
        }
        labels.push_back(static_cast<int>(UniformIndex(rng, static_cast<uint64_t>(levels))));
      }
      auto data = PvlData::Create(FromScaled(pts, labels, levels));
      REQUIRE(data);
      const double radii[] = {0.25, 0.5, 1.0, 2.0};
      const double r = radii[UniformIndex(rng, 4)];
      const int n = 1 + static_cast<int>(UniformIndex(rng, 6));
      const int m = 1 + static_cast<int>(UniformIndex(rng, static_cast<uint64_t>(size) + 2));
      const double ts[] = {0.0, 0.3, 0.5, 1.0};
      const double t = ts[UniformIndex(rng, 4)];
      for (int level = 0; level < levels; ++level) {
        PvlOptions o;
        o.m = m;
        o.r = r;
        o.n = n;
        o.t = t;
        auto clf = PvlClassifier::Train(*data, level, o);
        REQUIRE(clf);
        Oracle oracle(*data, level, m, r, n, t);
        REQUIRE(clf->report().kept == oracle.kept);
        const int queries = size > 1000 ? 150 : 300;
        std::vector<double> q(static_cast<size_t>(dim));
        for (int k = 0; k < queries; ++k) {
          const int kind = static_cast<int>(UniformIndex(rng, 3));
          const auto& base = pts[UniformIndex(rng, pts.size())];
          if (kind == 0) {  // exactly at distance r from a training point along an axis
            q = base;
            q[UniformIndex(rng, static_cast<uint64_t>(dim))] += (UniformIndex(rng, 2) ? r : -r);
          } else if (kind == 1) {  // a training point itself
            q = base;
          } else {  // anywhere
            for (double& v : q) v = UniformReal(rng, -0.5, 9.5);
          }
          const PvlPrediction a = clf->PredictDetailed(q.data());
          const PvlPrediction b = oracle.Predict(q.data());
          INFO("size " << size << " dim " << dim << " level " << level << " r " << r << " n " << n
                       << " t " << t << " m " << m << " kind " << kind);
          REQUIRE(a.witnesses == b.witnesses);
          REQUIRE(a.votes == b.votes);
          REQUIRE(a.positive == b.positive);
          ++checked;
        }
      }
    }
  }
  CHECK(checked > 5000);
}

TEST_CASE("pvl: neighbours at exactly r are not witnesses (strict <)", "[pvl]") {
  auto data = PvlData::Create(FromScaled({{0.0}, {3.0}}, {0, 1}, 2));
  REQUIRE(data);
  PvlOptions o;
  o.r = 0.25;
  o.n = 1;
  auto clf = PvlClassifier::Train(*data, 0, o);
  REQUIRE(clf);
  const double at[] = {0.25}, inside[] = {0.2499999999}, minus[] = {-0.25};
  CHECK(clf->PredictDetailed(at).witnesses == 0);
  CHECK_FALSE(clf->Predict(at));
  CHECK_FALSE(clf->Predict(minus));
  CHECK(clf->PredictDetailed(inside).witnesses == 1);
  CHECK(clf->Predict(inside));
}

TEST_CASE("pvl: 3 votes of 10 witnesses pass t = 0.3 (division, not multiplication)", "[pvl]") {
  std::vector<std::vector<double>> pts;
  std::vector<int> labels;
  for (int i = 0; i < 10; ++i) {
    pts.push_back({0.01 * i});
    labels.push_back(i < 3 ? 0 : 1);
  }
  auto data = PvlData::Create(FromScaled(pts, labels, 2));
  REQUIRE(data);
  PvlOptions o;
  o.r = 1.0;
  o.n = 10;
  o.m = 10;
  o.t = 0.3;
  auto clf = PvlClassifier::Train(*data, 0, o);
  REQUIRE(clf);
  const double x[] = {0.05};
  const PvlPrediction p = clf->PredictDetailed(x);
  CHECK(p.witnesses == 10);
  CHECK(p.votes == 3);
  CHECK(p.positive);
  o.n = 11;  // too few witnesses
  CHECK_FALSE(PvlClassifier::Train(*data, 0, o)->Predict(x));
}

TEST_CASE("pvl: the vote fraction is a double division (7 of 25 passes t = 0.28)", "[pvl]") {
  // 7.0 / 25.0 == 0.28 in double, while 0.28 * 25 rounds to 7.000000000000001, so the
  // multiplied form `votes >= t * witnesses` would reject this query.
  CHECK_FALSE(7.0 >= 0.28 * 25.0);
  CHECK(PvlDecide(7, 25, 1, 0.28));
  std::vector<std::vector<double>> pts;
  std::vector<int> labels;
  for (int i = 0; i < 25; ++i) {
    pts.push_back({0.01 * i});
    labels.push_back(i < 7 ? 0 : 1);
  }
  auto data = PvlData::Create(FromScaled(pts, labels, 2));
  REQUIRE(data);
  PvlOptions o;
  o.r = 1.0;
  o.n = 25;
  o.m = 25;
  o.t = 0.28;
  const double x[] = {0.1};
  const PvlPrediction p = PvlClassifier::Train(*data, 0, o)->PredictDetailed(x);
  CHECK(p.witnesses == 25);
  CHECK(p.votes == 7);
  CHECK(p.positive);
}

TEST_CASE("pvl: margin ranking, ties by id, m >= #positives keeps all", "[pvl]") {
  PvlDataset ds = FromScaled({{-1.0}, {0.0}, {1.0}, {3.0}}, {0, 1, 0, 0}, 2);
  ds.ids = {"b", "neg", "a", "c"};
  auto data = PvlData::Create(ds);
  REQUIRE(data);
  PvlOptions o;
  o.r = 0.5;
  o.n = 1;
  o.m = 2;
  auto clf = PvlClassifier::Train(*data, 0, o);
  REQUIRE(clf);
  CHECK(clf->report().ranked == std::vector<std::string>{"c", "a", "b"});
  CHECK(clf->report().margins == std::vector<double>{3.0, 1.0, 1.0});
  CHECK(clf->report().kept == std::vector<std::string>{"c", "a"});
  CHECK(clf->report().positives == std::vector<std::string>{"b", "a", "c"});
  const double near_b[] = {-1.1};
  CHECK_FALSE(clf->Predict(near_b));  // b was not kept
  o.m = 3;
  CHECK(PvlClassifier::Train(*data, 0, o)->report().kept.size() == 3);
  o.m = 1000;
  auto all = PvlClassifier::Train(*data, 0, o);
  CHECK(all->report().kept.size() == 3);
  CHECK(all->Predict(near_b));
}

TEST_CASE("pvl: single class and empty level", "[pvl]") {
  auto data = PvlData::Create(FromScaled({{0.0}, {0.1}, {0.2}}, {0, 0, 0}, 2));
  REQUIRE(data);
  PvlOptions o;
  o.r = 0.15;
  o.n = 2;
  auto clf = PvlClassifier::Train(*data, 0, o);
  REQUIRE(clf);
  CHECK(std::isinf(clf->report().margins[0]));
  CHECK(clf->report().negatives == 0);
  const double x[] = {0.05}, far[] = {0.5};
  CHECK(clf->Predict(x));
  CHECK_FALSE(clf->Predict(far));
  auto empty = PvlClassifier::Train(*data, 1, o);  // a level without faces
  REQUIRE(empty);
  CHECK(empty->report().positives.empty());
  CHECK_FALSE(empty->Predict(x));
}

TEST_CASE("pvl: options and data are validated, naming the field", "[pvl]") {
  auto data = PvlData::Create(Sweep());
  REQUIRE(data);
  auto field_of = [&](PvlOptions o) {
    auto c = PvlClassifier::Train(*data, 0, o);
    return c ? std::string("ok") : c.error().field();
  };
  PvlOptions o;
  CHECK(field_of(o) == "ok");
  for (double r : {0.0, -1.0, std::numeric_limits<double>::infinity(),
                   std::numeric_limits<double>::quiet_NaN(), 1e7}) {
    o = {};
    o.r = r;
    CHECK(field_of(o) == "r");
  }
  o = {};
  o.n = 0;
  CHECK(field_of(o) == "n");
  o = {};
  o.t = 1.01;
  CHECK(field_of(o) == "t");
  o = {};
  o.t = std::numeric_limits<double>::quiet_NaN();
  CHECK(field_of(o) == "t");
  o = {};
  o.m = 0;
  CHECK(field_of(o) == "m");
  o = {};
  o.n = 64;  // r = auto needs more than n faces
  CHECK(field_of(o) == "n");
  o.r = 0.4;  // explicit r is fine
  CHECK(field_of(o) == "ok");
  auto bad_level = PvlClassifier::Train(*data, 4, PvlOptions{});
  REQUIRE_FALSE(bad_level);
  CHECK(bad_level.error().field() == "level");

  PvlDataset ds = Sweep();
  ds.ids[3] = ds.ids[2];
  CHECK(PvlData::Create(ds).error().field() == "ids");
  ds = Sweep();
  ds.labels[0] = 4;
  CHECK(PvlData::Create(ds).error().field() == "labels");
  ds = Sweep();
  ds.labels.pop_back();
  CHECK_FALSE(PvlData::Create(ds));
}

TEST_CASE("pvl: hold-one-out copy drops exactly one face", "[pvl]") {
  auto data = PvlData::Create(Sweep());
  REQUIRE(data);
  const PvlData fold = data->WithoutFace(5);
  REQUIRE(fold.size() == 63);
  CHECK(fold.id(5) == data->id(6));
  CHECK(fold.scaled_point(5)[2] == data->scaled_point(6)[2]);
  CHECK(fold.domain_upper() == data->domain_upper());
}

// Regression (issue 14): under scaling none, a face with lip_corner_extension 1e155 puts
// squared distances beyond DBL_MAX; the k-d tree's k-nearest search then found nothing and
// r = auto / the margins read the back() of an empty vector (SIGSEGV). Every finite input
// must train (or fail with a Status), and the nearest neighbours stay those of a full scan.
TEST_CASE("pvl: squared distances that overflow still find the k nearest", "[pvl]") {
  std::vector<std::vector<double>> pts = {
      {0.0, 0.0, 0.0}, {0.0, 0.1, 0.0}, {0.0, 0.2, 0.1}, {0.0, 0.3, 0.0},   {0.0, 0.4, 0.2},
      {0.0, 0.5, 0.0}, {0.0, 0.6, 0.1}, {0.0, 0.7, 0.0}, {0.0, 1e155, 0.0}, {0.0, 1e300, 1e300}};
  const std::vector<int> labels = {0, 0, 0, 0, 0, 1, 1, 1, 1, 1};
  auto data = PvlData::Create(FromScaled(pts, labels, 2));
  REQUIRE(data);
  PvlOptions o;  // r = auto, n = 6
  o.n = 3;
  for (int level = 0; level < 2; ++level) {
    auto clf = PvlClassifier::Train(*data, level, o);
    REQUIRE(clf);
    CHECK(std::isfinite(clf->params().r));
    CHECK(clf->report().margins.size() == 5);
    const Oracle oracle(*data, level, clf->params().m, clf->params().r, o.n, o.t);
    for (int i = 0; i < data->size(); ++i) {
      CHECK(clf->Predict(data->scaled_point(i)) == oracle.Predict(data->scaled_point(i)).positive);
    }
  }
  // Only far faces: every distance overflows, r = auto is not finite -> a Status, no crash.
  auto far = PvlData::Create(FromScaled({{0.0}, {1e300}, {-1e300}}, {0, 1, 0}, 2));
  REQUIRE(far);
  PvlOptions one;
  one.n = 1;
  auto clf = PvlClassifier::Train(*far, 0, one);
  if (!clf) CHECK(clf.error().field() == "r");
  one.r = 1.0;
  auto fixed = PvlClassifier::Train(*far, 0, one);
  REQUIRE(fixed);
  CHECK(std::isinf(fixed->report().margins[0]));
}

// Issue 19 §2: the default m is max(8, ceil(P / 4)) of the level's P positives (DefaultM);
// an explicit m is kept as given. The table is computed by hand from that formula.
TEST_CASE("pvl: the default m grows with the level's positives; an explicit m is kept", "[pvl]") {
  const std::vector<std::pair<int, int>> table = {{0, 8},    {1, 8},     {16, 8},     {32, 8},
                                                  {33, 9},   {36, 9},    {37, 10},    {100, 25},
                                                  {125, 32}, {500, 125}, {1250, 313}, {5000, 1250}};
  for (const auto& [positives, m] : table) {
    INFO("positives " << positives);
    CHECK(DefaultM(positives) == m);
  }
  // 41 positives on a line (level 0), 12 negatives (level 1) beyond them.
  std::vector<std::vector<double>> pts;
  std::vector<int> labels;
  for (int i = 0; i < 41; ++i) {
    pts.push_back({0.01 * i, 0.0});
    labels.push_back(0);
  }
  for (int i = 0; i < 12; ++i) {
    pts.push_back({0.5 + 0.01 * i, 0.0});
    labels.push_back(1);
  }
  auto data = PvlData::Create(FromScaled(pts, labels, 2));
  REQUIRE(data);
  PvlOptions o;
  o.r = 0.05;
  auto by_rule = PvlClassifier::Train(*data, 0, o);
  REQUIRE(by_rule);
  CHECK(by_rule->params().m == 11);  // ceil(41 / 4)
  CHECK(by_rule->params().m_default);
  REQUIRE(by_rule->report().kept.size() == 11);
  // The kept ones are the 11 farthest from the negatives: p000000..p000010.
  CHECK(by_rule->report().kept.front() == "p000000");
  CHECK(by_rule->report().kept.back() == "p000010");
  auto few = PvlClassifier::Train(*data, 1, o);  // 12 positives: the floor
  REQUIRE(few);
  CHECK(few->params().m == 8);
  CHECK(few->report().kept.size() == 8);
  o.m = 8;
  auto fixed = PvlClassifier::Train(*data, 0, o);
  REQUIRE(fixed);
  CHECK(fixed->params().m == 8);
  CHECK_FALSE(fixed->params().m_default);
  CHECK(fixed->report().kept.size() == 8);
  o.m = 0;
  CHECK(o.Validate().field() == "m");
}
