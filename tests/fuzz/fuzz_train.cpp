// libFuzzer target: training on arbitrary face sets and responses (issue 14: one face with
// lip_corner_extension 1e155 under --scaling none crashed every training with SIGSEGV).
// The bytes become training options, faces (features either inside kFeatureBounds or raw
// doubles: huge, tiny, negative, inf, NaN) and per-face rating aggregates, and go through
//   1. server TrainModel (server/model/train_model.h), as the trainer runs it;
//   2. core directly on the raw features (bounds not applied): Scaling::Fit, PvlData,
//      PvlClassifier::Train per level, PvlCover::Build and a short SampleExact.
// Oracles: no crash / sanitizer report / exception; TrainModel answers an outcome with a
// reason, and a published model's document parses back and rebuilds to the same text.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "server/model/model_json.h"
#include "server/model/train_model.h"
#include "smiled/pvl.h"
#include "smiled/sampler.h"
#include "smiled/scaling.h"

namespace {

using namespace smiled;
using namespace smiled::server;

// Reads bytes in order; past the end it reads zeros.
struct Reader {
  const std::uint8_t* data;
  std::size_t size;
  std::size_t pos = 0;
  std::uint8_t Byte() { return pos < size ? data[pos++] : 0; }
  double Raw() {
    std::uint64_t bits = 0;
    for (int i = 0; i < 8; ++i) bits = (bits << 8) | Byte();
    double v;
    std::memcpy(&v, &bits, sizeof v);
    return v;
  }
  bool done() const { return pos >= size; }
};

[[noreturn]] void Die(const std::string& what) {
  std::fprintf(stderr, "fuzz_train: %s\n", what.c_str());
  std::abort();
}

// A feature value: a tag below 224 is a point of the feature's bounds, else a raw double.
double Feature(Reader& in, int feature) {
  const std::uint8_t tag = in.Byte();
  if (tag >= 224) return in.Raw();
  const FeatureBound& b = kFeatureBounds[feature];
  return b.lower + (b.upper - b.lower) * static_cast<double>(tag) / 223.0;
}

TrainModelOptions Options(Reader& in) {
  TrainModelOptions o;
  const std::uint8_t a = in.Byte(), b = in.Byte(), c = in.Byte();
  o.scaling = static_cast<ScalingMethod>(a % 3);
  o.suppression.min_responses = 1 + (a >> 2) % 6;
  o.suppression.exclude_se_outliers = (a & 0x80) != 0;
  o.rebin.k_max = 2 + b % 4;
  o.rebin.alpha = (b & 0x80) ? 0.05 : 0.001;
  o.pvl.m = 1 + c % 10;
  o.pvl.n = 1 + (c >> 4) % 7;
  if (c & 0x08) o.pvl.r = 0.05 + 0.05 * (c % 16);
  return o;
}

storage::TrainingSnapshot Faces(Reader& in) {
  storage::TrainingSnapshot s;
  const int count = in.Byte() % 41;  // up to 40 faces
  for (int i = 0; i < count && !in.done(); ++i) {
    storage::FaceWithAggregate f;
    f.face.id = "f" + std::to_string(i);
    const double angle = Feature(in, 0), extension = Feature(in, 1), dental = Feature(in, 2);
    f.face.features = {angle, extension, dental};
    f.aggregate.n = in.Byte() % 40;
    f.aggregate.mean = 1.0 + 4.0 * in.Byte() / 255.0;
    const double sd = 2.0 * in.Byte() / 255.0;
    f.aggregate.m2 = f.aggregate.n > 1 ? sd * sd * static_cast<double>(f.aggregate.n - 1) : 0.0;
    s.responses += f.aggregate.n;
    s.faces.push_back(std::move(f));
  }
  s.fingerprint = "fuzz";
  return s;
}

void CheckTrainModel(const storage::TrainingSnapshot& s, const TrainModelOptions& o) {
  const ModelVersion v = TrainModel(s, o, {1, "2026-01-01T00:00:00.000Z", "fuzz"});
  if (v.outcome != TrainOutcome::kPublished) {
    if (v.model || v.reason.empty()) Die("an unpublished outcome without a reason, or a model");
    return;
  }
  if (!v.model || v.levels.size() != v.model->labels().size()) Die("published without reports");
  auto doc = ParseModelDocument(v.model->json());
  if (!doc) Die("the published document does not parse: " + doc.error().ToString());
  auto rebuilt = Model::Create(std::move(*doc));
  if (!rebuilt) Die("the published document does not rebuild: " + rebuilt.error().ToString());
  if ((*rebuilt)->json() != v.model->json()) Die("the rebuilt document differs");
  (void)v.model->Sample(0, 2, 1, {});
}

// Core on the raw features, as the trainer ran it before the bounds existed.
void CheckCore(const storage::TrainingSnapshot& s, const TrainModelOptions& o) {
  if (s.faces.size() < 2) return;
  PvlDataset ds;
  ds.features.resize(static_cast<Eigen::Index>(s.faces.size()), 3);
  for (std::size_t i = 0; i < s.faces.size(); ++i) {
    ds.features.row(static_cast<Eigen::Index>(i)) = s.faces[i].face.features.transpose();
    ds.ids.push_back(s.faces[i].face.id);
    ds.labels.push_back(static_cast<int>(s.faces[i].aggregate.n % 2));
  }
  ds.num_levels = 2;
  auto scaling = Scaling::Fit(o.scaling, ds.features);
  if (!scaling) return;
  ds.scaling = *scaling;
  auto data = PvlData::Create(std::move(ds));
  if (!data) return;
  for (int level = 0; level < 2; ++level) {
    auto clf = PvlClassifier::Train(*data, level, o.pvl);
    if (!clf) continue;
    auto cover = PvlCover::Build(*clf);
    if (!cover) continue;
    SampleOptions so;
    so.count = 2;
    so.max_attempts = 20000;
    (void)SampleExact(*cover, so);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  Reader in{data, size};
  const TrainModelOptions options = Options(in);
  const storage::TrainingSnapshot snapshot = Faces(in);
  CheckTrainModel(snapshot, options);
  CheckCore(snapshot, options);
  return 0;
}
