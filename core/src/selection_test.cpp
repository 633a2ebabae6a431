// Selection-aware Monte Carlo tests of the rebinning (issue 19); see smiled/selection_test.h.
#include "smiled/selection_test.h"

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <string>
#include <thread>
#include <utility>

#include "smiled/binning.h"
#include "smiled/random.h"

namespace smiled {
namespace {

constexpr std::uint64_t kAnovaStream = 1;
constexpr std::uint64_t kAdjacentStreamBase = 100;

// Standard normal deviates by Marsaglia's polar method (1964), from Uniform01 only (no
// std:: distribution, whose algorithm is implementation-defined): the same seed gives the
// same deviates everywhere std::log and std::sqrt are correctly rounded (glibc).
class NormalSource {
 public:
  explicit NormalSource(Rng rng) : rng_(rng) {}
  double Next() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    double u, v, s;
    do {
      u = 2.0 * Uniform01(rng_) - 1.0;
      v = 2.0 * Uniform01(rng_) - 1.0;
      s = u * u + v * v;
    } while (s >= 1.0 || s == 0.0);
    const double f = std::sqrt(-2.0 * std::log(s) / s);
    spare_ = v * f;
    has_spare_ = true;
    return u * f;
  }

 private:
  Rng rng_;
  bool has_spare_ = false;
  double spare_ = 0.0;
};

// The optimal k-partition of one sorted sample, without allocation after the first use
// (one workspace serves all B draws). Same recurrence and tie rule (smallest start) as
// OptimalPartitions, but over the raw values (simulated values have no ties) and with the
// last row reduced to its one needed cell: O((k-2) n log n + n) per sample.
class PartitionWorkspace {
 public:
  // x ascending, n >= k >= 1. Afterwards Within(q), q = 1..k, is the minimum within SS of a
  // q-partition of x, and (if bounds) Begin() the k-partition's cluster starts.
  void Run(std::span<const double> x, std::size_t k, bool bounds) {
    n_ = x.size();
    k_ = k;
    const double shift = x[n_ / 2];
    s1_.resize(n_ + 1);
    s2_.resize(n_ + 1);
    s1_[0] = s2_[0] = 0.0;
    for (std::size_t i = 0; i < n_; ++i) {
      const double d = x[i] - shift;
      s1_[i + 1] = s1_[i] + d;
      s2_[i + 1] = s2_[i] + d * d;
    }
    const double n1 = static_cast<double>(n_ + 1);
    margin_ = 16.0 * static_cast<double>(k + 1) * n1 * std::sqrt(n1) *
              std::numeric_limits<double>::epsilon() * s2_[n_];
    if (inv_.size() < n_ + 1) {
      inv_.resize(n_ + 1);
      inv_[0] = 0.0;
      for (std::size_t m = 1; m <= n_; ++m) inv_[m] = 1.0 / static_cast<double>(m);
    }
    const std::size_t full_rows = k >= 2 ? k - 1 : 1;  // rows 0..k-2 in full
    dp_.resize(full_rows * n_);
    arg_.resize(full_rows * n_);
    within_.assign(k, 0.0);
    for (std::size_t i = 0; i < n_; ++i) dp_[i] = Cost(0, i);
    for (std::size_t q = 1; q + 1 < k; ++q) Fill(q, q, n_ - 1, q, n_ - 1);
    for (std::size_t q = 0; q + 1 < k; ++q) within_[q] = dp_[q * n_ + n_ - 1];
    if (k == 1) {
      within_[0] = dp_[n_ - 1];
    } else {  // the last row's one cell: D[k-1][n-1]
      const std::size_t q = k - 1;
      const Best best = Scan(&dp_[(q - 1) * n_], n_ - 1, Floor(q, n_ - 1), n_ - 1);
      within_[q] = best.value;
      last_arg_ = best.j;
    }
    if (bounds) Backtrack();
  }
  double Within(std::size_t q) const { return within_[q - 1]; }
  std::span<const std::size_t> Begin() const { return begin_; }

 private:
  double Cost(std::size_t j, std::size_t i) const {
    const double s = s1_[i + 1] - s1_[j];
    return std::max(0.0, (s2_[i + 1] - s2_[j]) - s * s * inv_[i + 1 - j]);
  }
  struct Best {
    double value;
    std::size_t j;
  };
  // min over j in [a, b] of prev[j - 1] + Cost(j, i), and the smallest j attaining it (the
  // first strict improvement of a scan from a up), where prev is the row above.
  // The scan stops before j once prev[j - 1] - margin_ > best. Why this changes no value: in
  // exact arithmetic the row above is nondecreasing (the optimal cost of a prefix cannot drop
  // when it gains a point) and a Cost is >= 0, so every j' >= j has a candidate >= prev[j -
  // 1]. The computed DP values are off the exact ones (of the same choices, which the divide
  // and conquer already takes as exact) by less than margin_ / 2: the prefix sums of d = x -
  // shift carry |error| <= n u T in s2 and <= n u sqrt(n T) in s1 (T = s2_[n], u = eps / 2,
  // |s1| <= sqrt(n T)), so a Cost is off by <= (2 n + 4 n sqrt(n) + 8) u T <= 4 (n + 1)^1.5
  // eps T, and a value of row q sums q + 1 <= k of them. So each j' >= j is > best when
  // computed too (adding a Cost >= 0 rounds to no less than prev[j' - 1]), and can neither
  // win nor tie. Why: the last row's one cell scans every start; on clustered samples most
  // lie far above the optimum, where the prefix before j alone costs more than the best
  // (the partition was 60 % of the 4-level Rebin at 2,000 faces under callgrind; this stop
  // took 6 % of the Rebin's instructions off).
  Best Scan(const double* prev, std::size_t i, std::size_t a, std::size_t b) const {
    Best best{std::numeric_limits<double>::infinity(), a};
    for (std::size_t j = a; j <= b && !(prev[j - 1] - margin_ > best.value); ++j) {
      const double c = prev[j - 1] + Cost(j, i);
      if (c < best.value) best = {c, j};
    }
    return best;
  }
  // The least start row q's cell i can have: q, and the row above's start at i, since with
  // one cluster more the last one starts no earlier (Knuth's monotonicity, which holds with
  // the quadrangle inequality that the divide and conquer already rests on).
  std::size_t Floor(std::size_t q, std::size_t i) const {
    return q >= 2 ? std::max<std::size_t>(q, arg_[(q - 1) * n_ + i]) : q;
  }
  // Row q for i in [ilo, ihi], the optimal last start in [jlo, jhi] (monotone in i):
  // Ckmeans.1d.dp's fill_row_q_log_linear, as binning.cpp's FillRow.
  // One start left (jlo == jhi, and jlo <= ilo always) fixes every cell of [ilo, ihi], with
  // the value the scan of that one candidate gives: clustered samples have long runs of one
  // optimal start, filled here without the recursion (10 % of the 4-level Rebin's
  // instructions at 2,000 faces).
  void Fill(std::size_t q, std::size_t ilo, std::size_t ihi, std::size_t jlo, std::size_t jhi) {
    while (ilo <= ihi) {
      if (jlo == jhi) {
        const double prev = dp_[(q - 1) * n_ + jlo - 1];
        for (std::size_t i = ilo; i <= ihi; ++i) {
          dp_[q * n_ + i] = prev + Cost(jlo, i);
          arg_[q * n_ + i] = static_cast<std::uint32_t>(jlo);
        }
        return;
      }
      const std::size_t mid = ilo + (ihi - ilo) / 2;
      const Best best =
          Scan(&dp_[(q - 1) * n_], mid, std::max(jlo, Floor(q, mid)), std::min(jhi, mid));
      const std::size_t best_j = best.j;
      dp_[q * n_ + mid] = best.value;
      arg_[q * n_ + mid] = static_cast<std::uint32_t>(best_j);
      if (mid > ilo) Fill(q, ilo, mid - 1, jlo, best_j);
      ilo = mid + 1;  // the right half iteratively
      jlo = best_j;
    }
  }
  void Backtrack() {
    begin_.assign(k_ + 1, 0);
    begin_[k_] = n_;
    if (k_ == 1) return;
    std::size_t j = last_arg_;
    for (std::size_t q = k_ - 1; q >= 1; --q) {
      begin_[q] = j;
      if (q == 1) break;
      j = arg_[(q - 1) * n_ + j - 1];
    }
  }

  std::size_t n_ = 0, k_ = 0, last_arg_ = 0;
  double margin_ = 0.0;  // bounds twice the rounding error of a DP value (Scan)
  std::vector<double> s1_, s2_, inv_, dp_, within_;
  std::vector<std::uint32_t> arg_;
  std::vector<std::size_t> begin_;
};

Status CheckSe(std::span<const double> se) {
  for (std::size_t i = 0; i < se.size(); ++i) {
    if (!(std::isfinite(se[i]) && se[i] > 0.0)) {
      return Status::InvalidArgument("must be finite and > 0", "se[" + std::to_string(i) + "]");
    }
  }
  return Status::Ok();
}

double MeanSquare(std::span<const double> se) {
  double s = 0.0;
  for (double v : se) s += v * v;
  return s / static_cast<double>(se.size());
}

// F_se and the adjacent z^2 of sorted x with variances var (same order) cut at begin.
// total_ss and within_ss: the sample's total and within sums of squares.
BinSeparation Separation(std::span<const double> x, std::span<const double> var,
                         std::span<const std::size_t> begin, double total_ss, double within_ss,
                         double mean_var) {
  const std::size_t k = begin.size() - 1;
  BinSeparation out;
  out.f_se = (std::max(0.0, total_ss - within_ss) / static_cast<double>(k - 1)) / mean_var;
  out.adjacent.resize(k - 1);
  double prev_mean = 0.0, prev_v = 0.0;
  out.min_adjacent = std::numeric_limits<double>::infinity();
  for (std::size_t c = 0; c < k; ++c) {
    double s = 0.0, v = 0.0;
    for (std::size_t i = begin[c]; i < begin[c + 1]; ++i) {
      s += x[i];
      v += var[i];
    }
    const double m = static_cast<double>(begin[c + 1] - begin[c]);
    const double mean = s / m;
    const double vm = v / (m * m);
    if (c > 0) {
      const double d = mean - prev_mean;
      out.adjacent[c - 1] = d * d / (vm + prev_v);
      out.min_adjacent = std::min(out.min_adjacent, out.adjacent[c - 1]);
    }
    prev_mean = mean;
    prev_v = vm;
  }
  return out;
}

// A stable LSD radix sort of doubles by value, with the original positions carried along:
// the order of std::sort with the comparator (value, position), in O(n) per sample.
// Why: sorting each simulated sample was the largest cost of a draw (issue 19, "Cost"; the
// perf profile of 2,000 faces had it at 36 %), and under H0 a sort of the simulated means
// cannot be avoided. Keys are the IEEE-754 bits made order-preserving (sign bit flipped for
// positives, all bits for negatives); -0.0 is keyed as +0.0, so equal values keep their
// positions' order, as in the comparator. Passes of 8 bits (faster than 11 bits at n = 2,000
// in the profile: the counts fit in L1) over the keys' high 32 bits only; a pass whose digit
// is the same in every key is skipped. The order is then (high half, position), and an
// insertion pass over each run of equal high halves sorts it by the low half, stably: the
// order of the full keys. Why: simulated means share a high half (about 20 bits of mantissa)
// rarely (a few pairs among 2,000), so the four low passes cost more than the runs (the sort
// was 14 % of the 4-level Rebin's instructions at 2,000 faces). Values must not be NaN.
class RadixSorter {
 public:
  // Afterwards Position(i) is the original position of the i-th smallest value (ties in
  // position order).
  void Sort(std::span<const double> x) {
    if (!Passes(x, kPasses / 2)) Passes(x, 0);
  }
  std::size_t Position(std::size_t i) const { return pos_[i]; }

 private:
  static constexpr std::size_t kBits = 8;
  static constexpr std::size_t kBuckets = std::size_t{1} << kBits;
  static constexpr std::size_t kPasses = 64 / kBits;
  static std::size_t Digit(std::uint64_t key, std::size_t pass) {
    return static_cast<std::size_t>(key >> (pass * kBits)) & (kBuckets - 1);
  }
  // Keys and positions of x sorted by the passes first..kPasses-1; with first > 0, then the
  // runs of equal high halves by the low half, by insertion, unless that moves more than
  // 4 n entries (false: e.g. a sample within 2^-20 relative of one value; Sort then runs
  // every pass, so the order is the same either way).
  bool Passes(std::span<const double> x, std::size_t first) {
    const std::size_t n = x.size();
    key_.resize(n);
    pos_.resize(n);
    key_tmp_.resize(n);
    pos_tmp_.resize(n);
    std::fill(count_.begin(), count_.end(), 0u);
    for (std::size_t i = 0; i < n; ++i) {
      const auto bits = std::bit_cast<std::uint64_t>(x[i] + 0.0);  // -0.0 + 0.0 == +0.0
      key_[i] = (bits >> 63) != 0 ? ~bits : bits | (std::uint64_t{1} << 63);
      pos_[i] = static_cast<std::uint32_t>(i);
      for (std::size_t d = first; d < kPasses; ++d) ++count_[d * kBuckets + Digit(key_[i], d)];
    }
    for (std::size_t d = first; d < kPasses; ++d) {
      std::uint32_t* count = &count_[d * kBuckets];
      if (n == 0 || count[Digit(key_[0], d)] == n) continue;  // one digit: the pass is a no-op
      std::uint32_t sum = 0;
      for (std::size_t b = 0; b < kBuckets; ++b) sum += std::exchange(count[b], sum);
      for (std::size_t i = 0; i < n; ++i) {
        const std::uint32_t to = count[Digit(key_[i], d)]++;
        key_tmp_[to] = key_[i];
        pos_tmp_[to] = pos_[i];
      }
      key_.swap(key_tmp_);
      pos_.swap(pos_tmp_);
    }
    if (first == 0) return true;
    std::size_t budget = 4 * n;
    for (std::size_t i = 1; i < n; ++i) {
      const std::uint64_t key = key_[i];
      const std::uint32_t pos = pos_[i];
      std::size_t j = i;
      for (; j > 0 && key < key_[j - 1] && (key_[j - 1] >> 32) == (key >> 32); --j) {
        if (budget-- == 0) return false;
        key_[j] = key_[j - 1];
        pos_[j] = pos_[j - 1];
      }
      key_[j] = key;
      pos_[j] = pos;
    }
    return true;
  }
  std::vector<std::uint64_t> key_, key_tmp_;
  std::vector<std::uint32_t> pos_, pos_tmp_;
  std::vector<std::uint32_t> count_ = std::vector<std::uint32_t>(kPasses * kBuckets);
};

// Sum of squares about the mean, two-pass.
double TotalSs(std::span<const double> x) {
  const double mean = std::accumulate(x.begin(), x.end(), 0.0) / static_cast<double>(x.size());
  double ss = 0.0;
  for (double v : x) ss += (v - mean) * (v - mean);
  return ss;
}

// Evaluates one simulated sample: sorts (value, variance) pairs, partitions, measures.
class SampleEvaluator {
 public:
  SampleEvaluator(std::span<const double> se, std::size_t k) : k_(k), mean_var_(MeanSquare(se)) {
    var_.resize(se.size());
    for (std::size_t i = 0; i < se.size(); ++i) var_[i] = se[i] * se[i];
    x_.resize(se.size());
    v_.resize(se.size());
  }
  // F_se of the optimal q-partition for every q in [2, k] (anova side; variances unused).
  void FAll(std::span<const double> sample, std::vector<double>& f) {
    sorter_.Sort(sample);
    for (std::size_t i = 0; i < x_.size(); ++i) x_[i] = sample[sorter_.Position(i)];
    ws_.Run(x_, k_, false);
    const double total = ws_.Within(1);
    f.resize(k_ - 1);
    for (std::size_t q = 2; q <= k_; ++q) {
      f[q - 2] = (std::max(0.0, total - ws_.Within(q)) / static_cast<double>(q - 1)) / mean_var_;
    }
  }
  // Whether F_se of every q in [2, k] is sure to be below observed[q - 2] without the sort
  // and the partition (the ANOVA's early exit: such a draw counts in no exceed).
  // Proof that FAll's F_q <= the bound below, in floating point. F_q = fl(fl(max(0, fl(T -
  // W_q)) / (q - 1)) / mean_var) with W_q >= 0 (a sum of costs clamped at 0), so F_q <=
  // fl(fl(T / (q - 1)) / mean_var) by monotone rounding, and the bound follows from any U >= T.
  // T = Cost(0, n - 1) <= S2, the rounded sum of fl(d_i^2), d_i = fl(x_i - m), m = the sorted
  // sample's element n/2 (a median); so T <= (1 + u)^(n+2) sum (x_i - m)^2, u = eps / 2.
  // sum (x_i - m)^2 = SS + n (mean - m)^2 <= 2 SS, since |mean - median| <= sd (population
  // sd: |E(X - m)| <= E|X - m| <= E|X - mean| <= sd). Here SS' = the two-pass sum in draw
  // order, about its rounded mean: SS' >= (1 - u)^(n+2) sum (x_i - mean')^2 >= (1 - u)^(n+2) SS.
  // So T <= 2 SS' (1 + u)^(n+2) / (1 - u)^(n+2) <= 2 SS' (1 + 3 (n + 2) u) < U = fl(2 SS' (1 +
  // 2 (n + 2) eps)) (the factor's rounding is far inside the gap). A strong observed
  // separation (the demo survey's, F_se in the thousands, where the null's F_se ~ 1..n / (q -
  // 1)) exits every draw here.
  bool BelowAll(std::span<const double> sample, std::span<const double> observed) const {
    const auto n = static_cast<double>(sample.size());
    double sum = 0.0;
    for (double v : sample) sum += v;
    const double mean = sum / n;
    double ss = 0.0;
    for (double v : sample) ss += (v - mean) * (v - mean);
    const double u = 2.0 * ss * (1.0 + 2.0 * (n + 2.0) * std::numeric_limits<double>::epsilon());
    for (std::size_t q = 2; q <= k_; ++q) {
      if (!((u / static_cast<double>(q - 1)) / mean_var_ < observed[q - 2])) return false;
    }
    return true;
  }
  // The separation of the optimal k-partition.
  BinSeparation Full(std::span<const double> sample) {
    sorter_.Sort(sample);
    for (std::size_t i = 0; i < x_.size(); ++i) {
      x_[i] = sample[sorter_.Position(i)];
      v_[i] = var_[sorter_.Position(i)];
    }
    ws_.Run(x_, k_, true);
    return Separation(x_, v_, ws_.Begin(), ws_.Within(1), ws_.Within(k_), mean_var_);
  }

 private:
  std::size_t k_;
  double mean_var_;
  std::vector<double> var_, x_, v_;
  RadixSorter sorter_;
  PartitionWorkspace ws_;
};

// The simulated samples of one test, drawn in order from one stream and evaluated on up to
// kMaxThreads threads. draw(sample) fills the next sample (sequentially, on the calling
// thread: the numbers never depend on the thread count); evaluate(worker, b, sample)
// measures sample b on worker `worker` (each worker owns its evaluator, so no state is
// shared; which worker takes which sample does not change any result). Samples are drawn in
// blocks of about kBlockValues values, two blocks at a time, so memory stays bounded at any n
// (8 MB): while the helpers evaluate one block, the calling thread draws the next, then
// joins the evaluation (the draws are sequential and were a third of the CPU time at 2,000
// faces, idle time for the helpers when they did not overlap).
//
// Why threads: a draw costs O(k n log n) and B = 999 draws per test, 4 tests per rebin; the
// draws are independent, so the cost divides by the cores (issue 19: <= 200 ms at 2,000
// faces). Small problems stay on the calling thread, where a thread costs more than it saves.
constexpr std::size_t kMaxThreads = 4;
constexpr std::size_t kBlockValues = std::size_t{1} << 19;
constexpr std::size_t kThreadMinValues = std::size_t{1} << 17;  // n * draws below: one thread

std::size_t DrawThreads(std::size_t n, std::size_t draws) {
  if (n * draws < kThreadMinValues) return 1;
  const std::size_t hw = std::max(1u, std::thread::hardware_concurrency());
  return std::min({hw, kMaxThreads, draws});
}

// stop(done) is called on the calling thread after each block, once draws [0, done) are all
// evaluated; true ends the loop (a sequential test, SelectionTestOptions::stop_after). Blocks
// start at `first_block` samples and double up to the memory bound, so a test that stops
// early evaluates few draws past its stop; the block drawn meanwhile is discarded (draws
// only, about a third of a sample's cost).
template <class Draw, class Evaluate, class Stop>
void ForEachDraw(std::size_t draws, std::size_t n, std::size_t threads, std::size_t first_block,
                 Draw&& draw, Evaluate&& evaluate, Stop&& stop) {
  const std::size_t max_block = std::clamp<std::size_t>(kBlockValues / std::max<std::size_t>(n, 1),
                                                        1, std::max<std::size_t>(draws, 1));
  std::vector<double> buffer[2];
  const auto fill = [&](std::vector<double>& to, std::size_t count) {
    to.resize(count * n);
    for (std::size_t j = 0; j < count; ++j) draw(std::span<double>(to.data() + j * n, n));
  };
  std::size_t size = std::clamp<std::size_t>(first_block, 1, max_block);
  std::size_t m = std::min(size, draws);
  if (draws > 0) fill(buffer[0], m);
  for (std::size_t first = 0, cur = 0; first < draws; cur ^= 1) {
    const double* samples = buffer[cur].data();
    const std::size_t next_first = first + m;
    size = std::min(max_block, 2 * size);
    const std::size_t next_m = next_first < draws ? std::min(size, draws - next_first) : 0;
    std::atomic<std::size_t> next{0};
    const auto work = [&](std::size_t worker) {
      for (std::size_t j = next++; j < m; j = next++) {
        evaluate(worker, first + j, std::span<const double>(samples + j * n, n));
      }
    };
    {
      std::vector<std::jthread> helpers;
      for (std::size_t w = 1; w < std::min(threads, m); ++w) helpers.emplace_back(work, w);
      if (next_m > 0) {
        if (helpers.empty()) work(0);  // one thread: this block first, then the next
        fill(buffer[cur ^ 1], next_m);
      }
      work(0);  // (a no-op when the block is already done)
    }  // the helpers join here, so the buffer they read is refilled (with block i + 2) only
       // after they are done
    if (stop(next_first)) return;
    first = next_first;
    m = next_m;
  }
}

// ForEachDraw without a stop: B draws in blocks of the memory bound.
template <class Draw, class Evaluate>
void ForEachDraw(std::size_t draws, std::size_t n, std::size_t threads, Draw&& draw,
                 Evaluate&& evaluate) {
  ForEachDraw(draws, n, threads, draws, std::forward<Draw>(draw), std::forward<Evaluate>(evaluate),
              [](std::size_t) { return false; });
}

Status CheckSample(std::span<const double> sample, std::size_t n, std::size_t k,
                   std::size_t index) {
  const std::string field = "samples[" + std::to_string(index) + "]";
  if (sample.size() != n) {
    return Status::InvalidArgument(
        "has " + std::to_string(sample.size()) + " values, expected " + std::to_string(n), field);
  }
  if (n < k) return Status::InvalidArgument("fewer values than k", field);
  for (double v : sample) {
    if (!std::isfinite(v)) return Status::InvalidArgument("must be finite", field);
  }
  return Status::Ok();
}

MonteCarloP FromCount(double observed, std::int64_t exceed, std::int64_t draws) {
  return {observed, exceed, draws,
          static_cast<double>(1 + exceed) / static_cast<double>(1 + draws)};
}

MonteCarloP Rank(double observed, std::span<const double> simulated) {
  std::int64_t exceed = 0;
  for (double s : simulated) exceed += s >= observed ? 1 : 0;
  return FromCount(observed, exceed, static_cast<std::int64_t>(simulated.size()));
}

Status CheckObserved(const ObservedBins& o) {
  if (o.se.size() != o.sorted_means.size()) {
    return Status::InvalidArgument("se and means differ in size", "se");
  }
  if (Status s = CheckSe(o.se); !s.ok()) return s;
  const std::size_t n = o.sorted_means.size();
  if (o.begin.size() < 3 || o.begin.front() != 0 || o.begin.back() != n) {
    return Status::InvalidArgument("needs k + 1 >= 3 entries from 0 to n", "begin");
  }
  for (std::size_t c = 0; c + 1 < o.begin.size(); ++c) {
    if (o.begin[c] >= o.begin[c + 1]) {
      return Status::InvalidArgument("must be strictly increasing", "begin");
    }
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(o.sorted_means[i]) || (i > 0 && o.sorted_means[i] < o.sorted_means[i - 1])) {
      return Status::InvalidArgument("must be finite and ascending",
                                     "sorted_means[" + std::to_string(i) + "]");
    }
  }
  return Status::Ok();
}

// The observed statistics, from the same formulas as the simulated ones.
BinSeparation ObservedSeparation(const ObservedBins& o) {
  std::vector<double> var(o.se.size());
  for (std::size_t i = 0; i < var.size(); ++i) var[i] = o.se[i] * o.se[i];
  double within = 0.0;
  for (std::size_t c = 0; c + 1 < o.begin.size(); ++c) {
    within += TotalSs(o.sorted_means.subspan(o.begin[c], o.begin[c + 1] - o.begin[c]));
  }
  return Separation(o.sorted_means, var, o.begin, TotalSs(o.sorted_means), within,
                    MeanSquare(o.se));
}

// Fills `result` from the observed separation and the two simulated statistic vectors.
void Conclude(const BinSeparation& obs, SelectionTestResult& result) {
  result.anova = Rank(obs.f_se, result.anova_null);
  result.adjacent.clear();
  for (double z2 : obs.adjacent) result.adjacent.push_back(Rank(z2, result.adjacent_null));
}

// The B samples of the one-mean null (se_i z_i: F_se is shift-invariant, so the common
// mean is 0), drawn from the ANOVA stream; evaluate(worker, evaluator, b, sample) measures
// draw b with the worker's own evaluator (k_max bins).
template <class Evaluate>
void ForEachAnovaDraw(std::span<const double> se, std::size_t k_max,
                      const SelectionTestOptions& options, Evaluate&& evaluate) {
  const auto draws = static_cast<std::size_t>(options.draws);
  NormalSource normal(MakeRng(options.seed, kAnovaStream));
  const std::size_t threads = DrawThreads(se.size(), draws);
  std::vector<SampleEvaluator> eval(threads, SampleEvaluator(se, k_max));
  ForEachDraw(
      draws, se.size(), threads,
      [&](std::span<double> sample) {
        for (std::size_t i = 0; i < se.size(); ++i) sample[i] = se[i] * normal.Next();
      },
      [&](std::size_t w, std::size_t b, std::span<const double> sample) {
        evaluate(w, eval[w], b, sample);
      });
}

// F_se of the optimal q-partition, q = 2..k_max, of every one-mean null draw. Element q-2,
// draw b.
std::vector<std::vector<double>> AnovaNull(std::span<const double> se, std::size_t k_max,
                                           const SelectionTestOptions& options) {
  std::vector<std::vector<double>> out(
      k_max - 1, std::vector<double>(static_cast<std::size_t>(options.draws)));
  std::vector<std::vector<double>> f(kMaxThreads);
  ForEachAnovaDraw(
      se, k_max, options,
      [&](std::size_t w, SampleEvaluator& eval, std::size_t b, std::span<const double> sample) {
        eval.FAll(sample, f[w]);
        for (std::size_t q = 0; q + 1 < k_max; ++q) out[q][b] = f[w][q];
      });
  return out;
}

// #{F_se of the q-partition >= observed[q - 2]} over the same draws as AnovaNull, q =
// 2..k_max: a draw whose F_se cannot reach any observed value is not partitioned
// (SampleEvaluator::BelowAll), so the counts equal AnovaNull's exactly.
std::vector<std::int64_t> AnovaExceed(std::span<const double> se, std::span<const double> observed,
                                      std::size_t k_max, const SelectionTestOptions& options) {
  std::vector<std::vector<std::int64_t>> exceed(kMaxThreads, std::vector<std::int64_t>(k_max - 1));
  std::vector<std::vector<double>> f(kMaxThreads);
  ForEachAnovaDraw(
      se, k_max, options,
      [&](std::size_t w, SampleEvaluator& eval, std::size_t, std::span<const double> sample) {
        if (eval.BelowAll(sample, observed)) return;
        eval.FAll(sample, f[w]);
        for (std::size_t q = 0; q + 1 < k_max; ++q) {
          exceed[w][q] += f[w][q] >= observed[q] ? 1 : 0;
        }
      });
  std::vector<std::int64_t> total(k_max - 1);
  for (const auto& e : exceed) {
    for (std::size_t q = 0; q < total.size(); ++q) total[q] += e[q];
  }
  return total;
}

}  // namespace

Status SelectionTestOptions::Validate() const {
  if (draws < 1 || draws > 100000) {
    return Status::InvalidArgument("must be in [1, 100000], got " + std::to_string(draws), "draws");
  }
  if (stop_after < 0 || stop_after > draws) {
    return Status::InvalidArgument(
        "must be in [0, draws = " + std::to_string(draws) + "], got " + std::to_string(stop_after),
        "stop_after");
  }
  return Status::Ok();
}

Result<BinSeparation> SeparationOf(std::span<const double> sorted_means, std::span<const double> se,
                                   std::span<const std::size_t> begin) {
  const ObservedBins o{sorted_means, se, begin};
  if (Status s = CheckObserved(o); !s.ok()) return Unexpected(std::move(s));
  return ObservedSeparation(o);
}

Result<NullStatistics> NullStatisticsOf(std::span<const std::vector<double>> samples,
                                        std::span<const double> se, std::int64_t k) {
  if (k < 2) return Unexpected(Status::InvalidArgument("must be >= 2", "k"));
  if (Status s = CheckSe(se); !s.ok()) return Unexpected(std::move(s));
  const auto uk = static_cast<std::size_t>(k);
  for (std::size_t b = 0; b < samples.size(); ++b) {
    if (Status s = CheckSample(samples[b], se.size(), uk, b); !s.ok()) {
      return Unexpected(std::move(s));
    }
  }
  NullStatistics out;
  SampleEvaluator eval(se, uk);
  for (const std::vector<double>& sample : samples) {
    const BinSeparation sep = eval.Full(sample);
    out.f_se.push_back(sep.f_se);
    out.min_adjacent.push_back(sep.min_adjacent);
  }
  return out;
}

Result<std::vector<double>> NullCentres(std::span<const double> sorted_means, std::int64_t levels) {
  auto part = OptimalPartition(sorted_means, levels);
  if (!part) return Unexpected(part.error());
  std::vector<double> centres(sorted_means.size());
  for (std::size_t c = 0; c + 1 < part->begin.size(); ++c) {
    for (std::size_t i = part->begin[c]; i < part->begin[c + 1]; ++i) centres[i] = part->mean[c];
  }
  return centres;
}

Result<SelectionTestResult> SelectionTestWithSamples(
    const ObservedBins& observed, std::span<const std::vector<double>> anova_samples,
    std::span<const std::vector<double>> adjacent_samples) {
  if (Status s = CheckObserved(observed); !s.ok()) return Unexpected(std::move(s));
  if (anova_samples.empty() || adjacent_samples.empty()) {
    return Unexpected(Status::InvalidArgument("no null samples", "samples"));
  }
  const auto k = static_cast<std::int64_t>(observed.begin.size() - 1);
  auto anova = NullStatisticsOf(anova_samples, observed.se, k);
  if (!anova) return Unexpected(anova.error());
  auto adjacent = NullStatisticsOf(adjacent_samples, observed.se, k);
  if (!adjacent) return Unexpected(adjacent.error());
  SelectionTestResult out;
  out.k = k;
  out.anova_null = std::move(anova->f_se);
  out.adjacent_null = std::move(adjacent->min_adjacent);
  Conclude(ObservedSeparation(observed), out);
  return out;
}

Result<SelectionTestResult> SelectionTest(const ObservedBins& observed,
                                          const SelectionTestOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return Unexpected(std::move(s));
  if (Status s = CheckObserved(observed); !s.ok()) return Unexpected(std::move(s));
  const std::size_t k = observed.begin.size() - 1;
  SelectionTestResult out;
  out.k = static_cast<std::int64_t>(k);
  // ANOVA: the same draws as AnovaSelectionTests.
  out.anova_null = AnovaNull(observed.se, k, options)[k - 2];
  auto adjacent = AdjacentSelectionTests(observed, options);
  if (!adjacent) return Unexpected(adjacent.error());
  out.anova = Rank(ObservedSeparation(observed).f_se, out.anova_null);
  out.adjacent = std::move(adjacent->pairs);  // (a stopped test's p are not plain ranks)
  out.adjacent_null = std::move(adjacent->null);
  return out;
}

Result<AdjacentSelection> AdjacentSelectionTests(const ObservedBins& observed,
                                                 const SelectionTestOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return Unexpected(std::move(s));
  if (Status s = CheckObserved(observed); !s.ok()) return Unexpected(std::move(s));
  const std::size_t n = observed.sorted_means.size();
  const std::size_t k = observed.begin.size() - 1;
  auto centres = NullCentres(observed.sorted_means, static_cast<std::int64_t>(k - 1));
  if (!centres) return Unexpected(centres.error());
  NormalSource normal(MakeRng(options.seed, kAdjacentStreamBase + k));
  const auto draws = static_cast<std::size_t>(options.draws);
  const std::size_t threads = DrawThreads(n, draws);
  std::vector<SampleEvaluator> eval(threads, SampleEvaluator(observed.se, k));
  const std::vector<double> observed_z2 = ObservedSeparation(observed).adjacent;
  const double weakest = *std::min_element(observed_z2.begin(), observed_z2.end());
  // Sequential stopping (SelectionTestOptions::stop_after): the first L at which h draws are
  // >= the weakest pair's z^2, found in draw order, so L does not depend on the threads.
  const auto h = static_cast<std::size_t>(options.stop_after);
  std::size_t scanned = 0, hits = 0, run = draws;
  bool stopped = false;
  AdjacentSelection out;
  out.null.resize(draws);
  ForEachDraw(
      draws, n, threads, h > 0 ? 4 * h : draws,
      [&](std::span<double> sample) {
        for (std::size_t i = 0; i < n; ++i) {
          sample[i] = (*centres)[i] + observed.se[i] * normal.Next();
        }
      },
      [&](std::size_t w, std::size_t b, std::span<const double> sample) {
        out.null[b] = eval[w].Full(sample).min_adjacent;
      },
      [&](std::size_t done) {
        for (; h > 0 && scanned < done; ++scanned) {
          if (out.null[scanned] >= weakest && ++hits == h) {
            run = scanned + 1;
            stopped = true;
            return true;
          }
        }
        return false;
      });
  out.null.resize(run);
  for (double z2 : observed_z2) {
    MonteCarloP p = Rank(z2, out.null);
    if (stopped && p.exceed == static_cast<std::int64_t>(h)) {  // h at L: the weakest, and ties
      p.p = static_cast<double>(h) / static_cast<double>(run);
      p.stopped = true;
    }
    out.pairs.push_back(p);
  }
  return out;
}

Result<std::vector<MonteCarloP>> AnovaSelectionTests(std::span<const double> se,
                                                     std::span<const double> observed_f_se,
                                                     std::int64_t k_max,
                                                     const SelectionTestOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return Unexpected(std::move(s));
  if (k_max < 2) return Unexpected(Status::InvalidArgument("must be >= 2", "k_max"));
  const auto uk = static_cast<std::size_t>(k_max);
  if (observed_f_se.size() != uk - 1) {
    return Unexpected(Status::InvalidArgument("needs k_max - 1 values", "observed_f_se"));
  }
  if (se.size() < uk) return Unexpected(Status::InvalidArgument("fewer faces than k_max", "se"));
  if (Status s = CheckSe(se); !s.ok()) return Unexpected(std::move(s));
  const std::vector<std::int64_t> exceed = AnovaExceed(se, observed_f_se, uk, options);
  std::vector<MonteCarloP> out;
  for (std::size_t q = 2; q <= uk; ++q) {
    out.push_back(FromCount(observed_f_se[q - 2], exceed[q - 2], options.draws));
  }
  return out;
}

}  // namespace smiled
