// kdtree.h (private) — a nanoflann 1.4.3 k-d tree over row-major points it owns, with the
// exact strict-radius query PVL needs (DESIGN §4: "neighbour queries through a spatial
// index").
//
// nanoflann works with squared L2 distances and prunes with its own rounding, so the
// radius handed to it is inflated slightly and every candidate is re-tested with
// PvlDistance(q, p) < r: the answer is exactly that of a brute-force loop.
//
// Far points: a squared distance beyond DBL_MAX (coordinates apart by more than ~1e154,
// e.g. unscaled features) is +inf, and nanoflann neither reports nor keeps such a point
// (its k-NN result set only accepts distances below DBL_MAX) and prunes cells at +inf. So
// Nearest() tops up from a full scan whenever the tree returns fewer than k points: it
// always answers min(k, size()) points.
//
// Thread-safety: immutable after construction; queries may run concurrently.
#ifndef SMILED_CORE_SRC_KDTREE_H_
#define SMILED_CORE_SRC_KDTREE_H_

#include <algorithm>
#include <cstddef>
#include <memory>
#include <utility>
#include <vector>

#include <nanoflann.hpp>

#include "smiled/pvl.h"

namespace smiled::internal {

class PointIndex {
 public:
  PointIndex(std::vector<double> points, int dim)
      : cloud_{std::move(points), static_cast<std::size_t>(dim)} {
    if (cloud_.size() > 0) {
      tree_ = std::make_unique<Tree>(static_cast<int>(dim), cloud_,
                                     nanoflann::KDTreeSingleIndexAdaptorParams(8));
    }
  }
  PointIndex(const PointIndex&) = delete;
  PointIndex& operator=(const PointIndex&) = delete;

  std::size_t size() const { return cloud_.size(); }
  int dim() const { return static_cast<int>(cloud_.dim); }
  const double* point(std::size_t i) const { return cloud_.pts.data() + i * cloud_.dim; }
  const std::vector<double>& points() const { return cloud_.pts; }

  // Calls f(i) for every point i with PvlDistance(q, point(i)) < r, in unspecified order.
  template <typename F>
  void ForEachWithin(const double* q, double r, F&& f) const {
    if (!tree_) return;
    const double inflated = r * (1.0 + 1e-9) + 1e-300;
    Callback<F> cb{inflated * inflated, q, r, this, f};
    tree_->radiusSearchCustomCallback(q, cb, nanoflann::SearchParams(32, 0.0f, false));
  }

  // The min(k, size()) nearest points to q, as (index, PvlDistance), sorted by distance
  // (ties by index).
  std::vector<std::pair<std::size_t, double>> Nearest(const double* q, std::size_t k) const {
    std::vector<std::pair<std::size_t, double>> out;
    if (!tree_ || k == 0) return out;
    k = std::min(k, size());
    std::vector<std::size_t> idx(k);
    std::vector<double> d2(k);
    const std::size_t found = tree_->knnSearch(q, k, idx.data(), d2.data());
    if (found < k) return NearestByScan(q, k);  // some squared distances overflowed
    out.reserve(found);
    for (std::size_t j = 0; j < found; ++j) {
      out.emplace_back(idx[j], PvlDistance(q, point(idx[j]), dim()));
    }
    std::sort(out.begin(), out.end(), ByDistance);
    return out;
  }

 private:
  static bool ByDistance(const std::pair<std::size_t, double>& a,
                         const std::pair<std::size_t, double>& b) {
    return a.second < b.second || (a.second == b.second && a.first < b.first);
  }

  // Nearest() by computing every distance (+inf included, never NaN for finite points).
  std::vector<std::pair<std::size_t, double>> NearestByScan(const double* q, std::size_t k) const {
    std::vector<std::pair<std::size_t, double>> all;
    all.reserve(size());
    for (std::size_t i = 0; i < size(); ++i) all.emplace_back(i, PvlDistance(q, point(i), dim()));
    std::partial_sort(all.begin(), all.begin() + static_cast<std::ptrdiff_t>(k), all.end(),
                      ByDistance);
    all.resize(k);
    return all;
  }

  struct Cloud {
    std::vector<double> pts;
    std::size_t dim;
    std::size_t kdtree_get_point_count() const { return dim == 0 ? 0 : pts.size() / dim; }
    double kdtree_get_pt(std::size_t i, std::size_t d) const { return pts[i * dim + d]; }
    template <class BBox>
    bool kdtree_get_bbox(BBox&) const {
      return false;
    }
    std::size_t size() const { return kdtree_get_point_count(); }
  };
  using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, Cloud>,
                                                   Cloud, -1, std::size_t>;

  // nanoflann result-set protocol (RadiusResultSet's interface): worstDist/addPoint/full.
  template <typename F>
  struct Callback {
    double radius_sq;
    const double* q;
    double r;
    const PointIndex* self;
    F& f;
    double worstDist() const { return radius_sq; }
    bool full() const { return true; }
    std::size_t size() const { return 0; }
    bool addPoint(double /*dist_sq*/, std::size_t index) {
      if (PvlDistance(q, self->point(index), self->dim()) < r) f(index);
      return true;
    }
  };

  Cloud cloud_;
  std::unique_ptr<Tree> tree_;
};

}  // namespace smiled::internal

#endif  // SMILED_CORE_SRC_KDTREE_H_
