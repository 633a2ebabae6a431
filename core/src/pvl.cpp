// PVL classifier: Algorithm 1 of the report (TR 17-002) as DESIGN §4 states it.
#include "smiled/pvl.h"

#include <algorithm>
#include <cstddef>
#include <cstdio>
#include <limits>
#include <numeric>
#include <set>
#include <string>
#include <string_view>
#include <utility>

#include "kdtree.h"

namespace smiled {

namespace {

constexpr int kMaxCount = 1'000'000;

std::string Num(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

}  // namespace

int DefaultM(int positives) {
  const int p = std::max(positives, 0);
  return std::max(kDefaultMFloor, (p + kDefaultMDivisor - 1) / kDefaultMDivisor);
}

Status PvlOptions::Validate() const {
  if (m && (*m < 1 || *m > kMaxCount)) {
    return Status::InvalidArgument("m must be in [1, 1000000]", "m");
  }
  if (r.has_value() && !(std::isfinite(*r) && *r >= 1e-12 && *r <= 1e6)) {
    return Status::InvalidArgument("r must be finite and in [1e-12, 1e6] (or auto)", "r");
  }
  if (n < 1 || n > kMaxCount) return Status::InvalidArgument("n must be in [1, 1000000]", "n");
  if (!(t >= 0.0 && t <= 1.0)) return Status::InvalidArgument("t must be in [0, 1]", "t");
  if (!(std::isfinite(r_auto_factor) && r_auto_factor > 0.0 && r_auto_factor <= 100.0)) {
    return Status::InvalidArgument("r_auto_factor must be in (0, 100]", "r_auto_factor");
  }
  return Status::Ok();
}

Status PvlDataset::Validate() const {
  const auto rows = static_cast<std::size_t>(features.rows());
  if (ids.size() != rows) return Status::InvalidArgument("one id per feature row", "ids");
  if (labels.size() != rows) return Status::InvalidArgument("one label per feature row", "labels");
  if (rows > static_cast<std::size_t>(std::numeric_limits<int>::max() / 2)) {
    return Status::InvalidArgument("too many faces", "features");
  }
  if (num_levels < 1 || num_levels > 1000) {
    return Status::InvalidArgument("num_levels must be in [1, 1000]", "num_levels");
  }
  if (Status s = scaling.Validate(); !s.ok()) return s;
  if (features.cols() != scaling.dim()) {
    return Status::InvalidArgument("features and scaling differ in dimension", "features");
  }
  if (!features.allFinite()) return Status::InvalidArgument("features must be finite", "features");
  std::set<std::string_view> seen;
  for (std::size_t i = 0; i < rows; ++i) {
    if (ids[i].empty()) return Status::InvalidArgument("empty face id", "ids");
    if (!seen.insert(ids[i]).second) {
      return Status::InvalidArgument("duplicate face id '" + ids[i] + "'", "ids");
    }
    if (labels[i] < 0 || labels[i] >= num_levels) {
      return Status::InvalidArgument("label of '" + ids[i] + "' outside [0, num_levels)", "labels");
    }
  }
  if (domain_lower.size() != 0 || domain_upper.size() != 0) {
    if (domain_lower.size() != scaling.dim() || domain_upper.size() != scaling.dim()) {
      return Status::InvalidArgument("domain bounds need one value per feature", "domain_lower");
    }
    if (!domain_lower.allFinite() || !domain_upper.allFinite() ||
        (domain_lower.array() > domain_upper.array()).any()) {
      return Status::InvalidArgument("domain bounds must be finite with lower <= upper",
                                     "domain_lower");
    }
  }
  return Status::Ok();
}

// ---------------------------------------------------------------------------------- PvlData

struct PvlData::Impl {
  PvlDataset dataset;
  int dim = 0;
  std::vector<double> scaled;  // row-major
  Eigen::VectorXd domain_lower, domain_upper;
};

Result<PvlData> PvlData::Create(PvlDataset dataset) {
  if (Status s = dataset.Validate(); !s.ok()) return Unexpected(s);
  if (dataset.features.rows() == 0) {
    return Unexpected(Status::InvalidArgument("PVL needs at least one face", "features"));
  }
  auto impl = std::make_shared<Impl>();
  impl->dim = dataset.scaling.dim();
  const Eigen::MatrixXd s = dataset.scaling.ForwardRows(dataset.features);
  if (!s.allFinite()) {
    return Unexpected(
        Status::InvalidArgument("features are not finite once scaled (too far apart)", "features"));
  }
  impl->scaled.resize(static_cast<std::size_t>(s.size()));
  for (Eigen::Index i = 0; i < s.rows(); ++i) {
    for (Eigen::Index j = 0; j < s.cols(); ++j) {
      impl->scaled[static_cast<std::size_t>(i * s.cols() + j)] = s(i, j);
    }
  }
  const bool own_domain = dataset.domain_lower.size() != 0;
  impl->domain_lower =
      dataset.scaling.Forward(own_domain ? dataset.domain_lower : dataset.scaling.lower);
  impl->domain_upper =
      dataset.scaling.Forward(own_domain ? dataset.domain_upper : dataset.scaling.upper);
  impl->dataset = std::move(dataset);
  return PvlData(std::move(impl));
}

int PvlData::size() const { return static_cast<int>(impl_->dataset.ids.size()); }
int PvlData::dim() const { return impl_->dim; }
int PvlData::num_levels() const { return impl_->dataset.num_levels; }
const PvlDataset& PvlData::dataset() const { return impl_->dataset; }
const Scaling& PvlData::scaling() const { return impl_->dataset.scaling; }
const std::string& PvlData::id(int face) const {
  return impl_->dataset.ids[static_cast<std::size_t>(face)];
}
int PvlData::label(int face) const { return impl_->dataset.labels[static_cast<std::size_t>(face)]; }
const double* PvlData::scaled_point(int face) const {
  return impl_->scaled.data() + static_cast<std::size_t>(face) * static_cast<std::size_t>(dim());
}
const Eigen::VectorXd& PvlData::domain_lower() const { return impl_->domain_lower; }
const Eigen::VectorXd& PvlData::domain_upper() const { return impl_->domain_upper; }

Result<double> PvlData::AutoRadius(int n, double factor) const {
  if (n < 1 || n >= size()) {
    return Unexpected(Status::InvalidArgument("r = auto needs more than n = " + std::to_string(n) +
                                                  " faces (have " + std::to_string(size()) +
                                                  "); give r explicitly",
                                              "n"));
  }
  // The (n+1)-th smallest distance to all faces (self included, at 0) is the n-th smallest
  // to the other faces, duplicates included.
  internal::PointIndex index(impl_->scaled, dim());
  std::vector<double> nth(static_cast<std::size_t>(size()));
  const auto k = static_cast<std::size_t>(n) + 1;
  for (int i = 0; i < size(); ++i) {
    const auto nearest = index.Nearest(scaled_point(i), k);
    nth[static_cast<std::size_t>(i)] = nearest.back().second;
  }
  std::sort(nth.begin(), nth.end());
  const std::size_t c = nth.size() / 2;
  const double median = nth.size() % 2 == 1 ? nth[c] : 0.5 * (nth[c - 1] + nth[c]);
  const double r = factor * median;
  if (!(r >= 1e-12) || !std::isfinite(r)) {
    return Unexpected(
        Status::OutOfRange("r = auto is " + Num(r) +
                               (std::isfinite(r) ? " (faces coincide)" : " (faces too far apart)") +
                               "; give r explicitly",
                           "r"));
  }
  return r;
}

PvlData PvlData::WithoutFace(int face) const {
  auto impl = std::make_shared<Impl>();
  const Impl& src = *impl_;
  const int rows = size();
  const int d = dim();
  PvlDataset& ds = impl->dataset;
  ds.num_levels = src.dataset.num_levels;
  ds.scaling = src.dataset.scaling;
  ds.domain_lower = src.dataset.domain_lower;
  ds.domain_upper = src.dataset.domain_upper;
  ds.features.resize(rows - 1, d);
  impl->dim = d;
  impl->scaled.reserve(static_cast<std::size_t>((rows - 1) * d));
  for (int i = 0, o = 0; i < rows; ++i) {
    if (i == face) continue;
    ds.ids.push_back(src.dataset.ids[static_cast<std::size_t>(i)]);
    ds.labels.push_back(src.dataset.labels[static_cast<std::size_t>(i)]);
    ds.features.row(o) = src.dataset.features.row(i);
    const double* p = scaled_point(i);
    impl->scaled.insert(impl->scaled.end(), p, p + d);
    ++o;
  }
  impl->domain_lower = src.domain_lower;
  impl->domain_upper = src.domain_upper;
  return PvlData(std::move(impl));
}

// ---------------------------------------------------------------------------- PvlClassifier

struct PvlClassifier::Impl {
  PvlData data;
  int level = 0;
  PvlParams params;
  PvlLevelReport report;
  std::vector<int> voter_face;
  std::vector<char> voter_positive;
  std::unique_ptr<internal::PointIndex> index;  // over the voters, in voter order

  explicit Impl(PvlData d) : data(std::move(d)) {}
  // Fills voter_face, voter_positive and index: `kept` (in order), then `neg`.
  void IndexVoters(const std::vector<int>& kept, const std::vector<int>& neg);
};

Result<PvlClassifier> PvlClassifier::Train(const PvlData& data, int level,
                                           const PvlOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return Unexpected(s);
  if (level < 0 || level >= data.num_levels()) {
    return Unexpected(Status::InvalidArgument("level " + std::to_string(level) + " outside [0, " +
                                                  std::to_string(data.num_levels()) + ")",
                                              "level"));
  }
  auto impl = std::make_shared<Impl>(data);
  PvlParams& p = impl->params;
  p.n = options.n;
  p.t = options.t;
  p.r_auto = !options.r.has_value();
  if (options.r.has_value()) {
    p.r = *options.r;
  } else {
    auto r = data.AutoRadius(options.n, options.r_auto_factor);
    if (!r) return Unexpected(r.error());
    p.r = *r;
  }
  impl->level = level;

  const int d = data.dim();
  // Step 1: one-vs-rest split.
  std::vector<int> pos, neg;
  for (int i = 0; i < data.size(); ++i) (data.label(i) == level ? pos : neg).push_back(i);
  p.m_default = !options.m.has_value();
  p.m = options.m ? *options.m : DefaultM(static_cast<int>(pos.size()));

  // Step 2: margin = distance to the nearest negative; rank descending, ties by id.
  std::vector<double> neg_pts;
  neg_pts.reserve(neg.size() * static_cast<std::size_t>(d));
  for (int i : neg) neg_pts.insert(neg_pts.end(), data.scaled_point(i), data.scaled_point(i) + d);
  internal::PointIndex neg_index(std::move(neg_pts), d);
  std::vector<double> margin(pos.size(), std::numeric_limits<double>::infinity());
  if (!neg.empty()) {
    for (std::size_t j = 0; j < pos.size(); ++j) {
      margin[j] = neg_index.Nearest(data.scaled_point(pos[j]), 1).front().second;
    }
  }
  std::vector<std::size_t> order(pos.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    if (margin[a] != margin[b]) return margin[a] > margin[b];
    return data.id(pos[a]) < data.id(pos[b]);
  });
  PvlLevelReport& rep = impl->report;
  rep.level = level;
  rep.params = p;
  rep.negatives = static_cast<int>(neg.size());
  for (int i : pos) rep.positives.push_back(data.id(i));
  const std::size_t keep = std::min(order.size(), static_cast<std::size_t>(p.m));
  for (std::size_t j = 0; j < order.size(); ++j) {
    rep.ranked.push_back(data.id(pos[order[j]]));
    rep.margins.push_back(margin[order[j]]);
    if (j < keep) rep.kept.push_back(data.id(pos[order[j]]));
  }

  std::vector<int> kept_faces(keep);
  for (std::size_t j = 0; j < keep; ++j) kept_faces[j] = pos[order[j]];
  impl->IndexVoters(kept_faces, neg);
  return PvlClassifier(std::move(impl));
}

void PvlClassifier::Impl::IndexVoters(const std::vector<int>& kept, const std::vector<int>& neg) {
  // Voters: kept positives in margin order, then negatives in data order.
  const int d = data.dim();
  std::vector<double> voters;
  voters.reserve((kept.size() + neg.size()) * static_cast<std::size_t>(d));
  auto add = [&](int face, bool positive) {
    voter_face.push_back(face);
    voter_positive.push_back(positive ? 1 : 0);
    voters.insert(voters.end(), data.scaled_point(face), data.scaled_point(face) + d);
  };
  for (int i : kept) add(i, true);
  for (int i : neg) add(i, false);
  index = std::make_unique<internal::PointIndex>(std::move(voters), d);
}

PvlClassifier internal::ClassifierFromVoters(const PvlData& data, int level,
                                             const PvlParams& params, const std::vector<int>& kept,
                                             const std::vector<int>& negatives) {
  auto impl = std::make_shared<PvlClassifier::Impl>(data);
  impl->level = level;
  impl->params = params;
  PvlLevelReport& rep = impl->report;
  rep.level = level;
  rep.params = params;
  rep.negatives = static_cast<int>(negatives.size());
  for (int i : kept) rep.kept.push_back(data.id(i));
  impl->IndexVoters(kept, negatives);
  return PvlClassifier(std::move(impl));
}

PvlPrediction PvlClassifier::PredictDetailed(const double* scaled) const {
  const Impl& im = *impl_;
  PvlPrediction out;
  const char* positive = im.voter_positive.data();
  im.index->ForEachWithin(scaled, im.params.r, [&](std::size_t i) {
    ++out.witnesses;
    out.votes += positive[i];
  });
  out.positive = PvlDecide(out.votes, out.witnesses, im.params.n, im.params.t);
  return out;
}

bool PvlClassifier::PredictRaw(const Eigen::VectorXd& raw) const {
  const Eigen::VectorXd s = impl_->data.scaling().Forward(raw);
  return Predict(s.data());
}

int PvlClassifier::level() const { return impl_->level; }
int PvlClassifier::dim() const { return impl_->data.dim(); }
const PvlParams& PvlClassifier::params() const { return impl_->params; }
const PvlLevelReport& PvlClassifier::report() const { return impl_->report; }
const PvlData& PvlClassifier::data() const { return impl_->data; }
int PvlClassifier::num_voters() const { return static_cast<int>(impl_->voter_face.size()); }
const double* PvlClassifier::voter_point(int voter) const {
  return impl_->index->point(static_cast<std::size_t>(voter));
}
bool PvlClassifier::voter_is_positive(int voter) const {
  return impl_->voter_positive[static_cast<std::size_t>(voter)] != 0;
}
int PvlClassifier::voter_face(int voter) const {
  return impl_->voter_face[static_cast<std::size_t>(voter)];
}

}  // namespace smiled
