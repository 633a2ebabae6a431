// The SampleResult of a finished sampling loop, shared by the PVL samplers (sampler.cpp) and
// the calibrated-region samplers (region_sample.cpp). Internal to core.
#ifndef SMILED_CORE_SRC_SAMPLE_RESULT_H_
#define SMILED_CORE_SRC_SAMPLE_RESULT_H_

#include <cstddef>
#include <string>
#include <utility>
#include <vector>

#include "smiled/sampler.h"
#include "smiled/scaling.h"

namespace smiled::internal {

// `pts` holds the accepted points, row-major with `dim` doubles each, in scaled space; the
// raw rows come from `scaling` (the scaled rows again when it is null: no classifier).
inline SampleResult FinishSample(const std::vector<double>& pts, int dim, const Scaling* scaling,
                                 std::size_t proposals, SampleTermination termination,
                                 std::string message) {
  const std::size_t rows = pts.size() / static_cast<std::size_t>(dim);
  SampleResult res;
  res.scaled.resize(static_cast<Eigen::Index>(rows), dim);
  for (std::size_t i = 0; i < rows; ++i) {
    for (int k = 0; k < dim; ++k) {
      res.scaled(static_cast<Eigen::Index>(i), k) =
          pts[i * static_cast<std::size_t>(dim) + static_cast<std::size_t>(k)];
    }
  }
  res.points = scaling ? scaling->InverseRows(res.scaled) : res.scaled;
  res.proposals = proposals;
  res.accepted = rows;
  res.acceptance_rate =
      proposals == 0 ? 0.0 : static_cast<double>(rows) / static_cast<double>(proposals);
  res.termination = termination;
  res.message = std::move(message);
  return res;
}

}  // namespace smiled::internal

#endif  // SMILED_CORE_SRC_SAMPLE_RESULT_H_
