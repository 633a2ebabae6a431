// kdtree.h (private) — a nanoflann 1.4.3 k-d tree over row-major points it owns, with the
// exact strict-radius query PVL needs (DESIGN §4: "neighbour queries through a spatial
// index").
//
// nanoflann works with squared L2 distances and prunes with its own rounding, so the
// radius handed to it is inflated slightly and every candidate is re-tested with
// PvlDistance(q, p) < r: the answer is exactly that of a brute-force loop.
//
// Thread-safety: immutable after construction; queries may run concurrently.
#ifndef SMILED_CORE_SRC_KDTREE_H_
#define SMILED_CORE_SRC_KDTREE_H_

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

  // The k nearest points to q (k <= size()), as (index, PvlDistance), sorted by distance.
  std::vector<std::pair<std::size_t, double>> Nearest(const double* q, std::size_t k) const {
    std::vector<std::pair<std::size_t, double>> out;
    if (!tree_ || k == 0) return out;
    std::vector<std::size_t> idx(k);
    std::vector<double> d2(k);
    const std::size_t found = tree_->knnSearch(q, k, idx.data(), d2.data());
    out.reserve(found);
    for (std::size_t j = 0; j < found; ++j) {
      out.emplace_back(idx[j], PvlDistance(q, point(idx[j]), dim()));
    }
    std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) {
      return a.second < b.second || (a.second == b.second && a.first < b.first);
    });
    return out;
  }

 private:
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
