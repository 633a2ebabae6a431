// The studentized range distribution: see smiled/studentized_range.h for the integrals.
#include "smiled/studentized_range.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include <boost/math/distributions/students_t.hpp>
#include <boost/math/quadrature/gauss.hpp>
#include <boost/math/quadrature/gauss_kronrod.hpp>

namespace smiled {
namespace {

constexpr double kInvSqrt2 = 0.70710678118654752440;
constexpr double kInvSqrt2Pi = 0.39894228040143267794;
constexpr double kLogPi = 1.14472988584940017414;
constexpr double kLog2Pi = 1.83787706640934548356;

double Phi(double x) { return 0.5 * std::erfc(-x * kInvSqrt2); }      // P(Z <= x)
double UpperPhi(double x) { return 0.5 * std::erfc(x * kInvSqrt2); }  // P(Z > x)
double NormalPdf(double x) { return kInvSqrt2Pi * std::exp(-0.5 * x * x); }

// ---- quadrature ----------------------------------------------------------------------

struct Panel {
  double a, b, value, error;
};

// 21-point Gauss-Kronrod rule on [a, b] with the embedded 10-point Gauss rule (node tables
// from Boost.Math, same layout as its integrate_non_adaptive_m1_1) and QUADPACK's QK21 error
// estimate: resasc * min(1, (200 |K - G| / resasc)^1.5), floored at 50 eps * resabs.
template <typename F>
Panel Gk21(const F& f, double a, double b) {
  using Kronrod = boost::math::quadrature::gauss_kronrod<double, 21>;
  using Gauss = boost::math::quadrature::gauss<double, 10>;
  const auto& x = Kronrod::abscissa();
  const auto& wk = Kronrod::weights();
  const auto& wg = Gauss::weights();
  constexpr std::size_t kHalf = 11;
  static_assert(std::tuple_size_v<std::decay_t<decltype(x)>> == kHalf);
  const double c = 0.5 * (a + b);
  const double h = 0.5 * (b - a);
  std::array<double, kHalf> fp{}, fm{};
  const double fc = f(c);
  double kronrod = fc * wk[0];
  double gauss = 0.0;
  double resabs = std::abs(fc) * wk[0];
  for (std::size_t i = 1; i < kHalf; ++i) {
    fp[i] = f(c + h * x[i]);
    fm[i] = f(c - h * x[i]);
    kronrod += (fp[i] + fm[i]) * wk[i];
    resabs += (std::abs(fp[i]) + std::abs(fm[i])) * wk[i];
    if (i % 2 == 1) gauss += (fp[i] + fm[i]) * wg[i / 2];  // Gauss nodes: odd indices
  }
  const double mean = 0.5 * kronrod;
  double resasc = wk[0] * std::abs(fc - mean);
  for (std::size_t i = 1; i < kHalf; ++i) {
    resasc += wk[i] * (std::abs(fp[i] - mean) + std::abs(fm[i] - mean));
  }
  const double ah = std::abs(h);
  resasc *= ah;
  resabs *= ah;
  double error = std::abs((kronrod - gauss) * h);
  if (resasc != 0.0 && error != 0.0) {
    error = resasc * std::min(1.0, std::pow(200.0 * error / resasc, 1.5));
  }
  constexpr double kEps = std::numeric_limits<double>::epsilon();
  if (resabs > std::numeric_limits<double>::min() / (50.0 * kEps)) {
    error = std::max(50.0 * kEps * resabs, error);
  }
  return {a, b, kronrod * h, error};
}

// Globally adaptive quadrature (QUADPACK QAG style): start from the panels between
// consecutive `breaks`, then repeatedly bisect the panel with the largest error estimate
// until the summed error is below max(abs_tol, rel_tol * |integral|) or `max_panels`.
template <typename F>
double Integrate(const F& f, const std::vector<double>& breaks, double rel_tol, double abs_tol,
                 std::size_t max_panels) {
  auto by_error = [](const Panel& l, const Panel& r) { return l.error < r.error; };
  std::vector<Panel> heap;
  heap.reserve(max_panels + 2);
  for (std::size_t i = 0; i + 1 < breaks.size(); ++i) {
    if (breaks[i + 1] > breaks[i]) heap.push_back(Gk21(f, breaks[i], breaks[i + 1]));
  }
  std::make_heap(heap.begin(), heap.end(), by_error);
  double total = 0.0;
  double error = 0.0;
  for (;;) {
    total = 0.0;
    error = 0.0;
    for (const Panel& p : heap) {
      total += p.value;
      error += p.error;
    }
    if (error <= std::max(abs_tol, rel_tol * std::abs(total)) || heap.size() >= max_panels ||
        heap.empty()) {
      break;
    }
    std::pop_heap(heap.begin(), heap.end(), by_error);
    const Panel worst = heap.back();
    heap.pop_back();
    const double mid = 0.5 * (worst.a + worst.b);
    if (!(mid > worst.a && mid < worst.b)) {  // cannot split further
      heap.push_back(worst);
      std::push_heap(heap.begin(), heap.end(), by_error);
      break;
    }
    heap.push_back(Gk21(f, worst.a, mid));
    std::push_heap(heap.begin(), heap.end(), by_error);
    heap.push_back(Gk21(f, mid, worst.b));
    std::push_heap(heap.begin(), heap.end(), by_error);
  }
  return total;
}

std::vector<double> UniformBreaks(double a, double b, int panels) {
  std::vector<double> out(static_cast<std::size_t>(panels) + 1);
  for (int i = 0; i <= panels; ++i) {
    out[static_cast<std::size_t>(i)] = a + (b - a) * static_cast<double>(i) / panels;
  }
  out.back() = b;
  return out;
}

constexpr double kInnerRelTol = 1e-12;
constexpr double kOuterRelTol = 1e-11;
constexpr std::size_t kInnerMaxPanels = 120;
constexpr std::size_t kOuterMaxPanels = 240;

// ---- the range of k normals (infinite df) ----------------------------------------------

// Phi(z) - Phi(z - w), w >= 0, formed from whichever tails avoid cancellation.
double NormalMass(double z, double w) {
  if (z - w >= 0.0) return UpperPhi(z - w) - UpperPhi(z);
  if (z <= 0.0) return Phi(z) - Phi(z - w);
  return 1.0 - UpperPhi(z) - Phi(z - w);
}

// P(range of k standard normals <= w) = k int phi(z) [Phi(z) - Phi(z-w)]^(k-1) dz.
double RangeCdf(double w, double k, double abs_tol) {
  if (w <= 0.0) return 0.0;
  const double m = k - 1.0;
  auto f = [w, k, m](double z) {
    const double d = NormalMass(z, w);
    return d > 0.0 ? k * NormalPdf(z) * std::pow(d, m) : 0.0;
  };
  // phi(z) < 1e-19 outside [-9.5, 9.5]; the integrand is below phi.
  static const std::vector<double> kBreaks = UniformBreaks(-9.5, 9.5, 6);
  return std::min(1.0, Integrate(f, kBreaks, kInnerRelTol, abs_tol, kInnerMaxPanels));
}

// P(range of k standard normals > w) = k int phi(z) {Phi(z)^(k-1) - [Phi(z)-Phi(z-w)]^(k-1)} dz,
// the braces as a^m (1 - (1 - b/a)^m) with a = Phi(z), b = Phi(z - w), m = k - 1.
double RangeSf(double w, double k, double abs_tol) {
  if (w <= 0.0) return 1.0;
  const double m = k - 1.0;
  auto f = [w, k, m](double z) {
    const double a = Phi(z);
    if (!(a > 0.0)) return 0.0;
    const double b = Phi(z - w);
    const double r = b / a;
    double bracket;
    if (r <= 0.5) {
      bracket = -std::expm1(m * std::log1p(-r));  // b small: keep its relative accuracy
    } else {
      bracket = 1.0 - std::pow(NormalMass(z, w) / a, m);  // (a - b)/a <= 1/2: no cancellation
    }
    return k * NormalPdf(z) * std::pow(a, m) * bracket;
  };
  // For large w the integrand ~ phi(z) Phi(z)^(k-2) phi(w - z) peaks at or right of z = w/2
  // with width ~1/sqrt 2; below w/2 - 9.5 it is < e^-90 of the peak.
  const double lo = std::max(-9.5, 0.5 * w - 9.5);
  const double hi = std::max(9.5, 0.5 * w + 9.5);
  const int panels = static_cast<int>(std::ceil((hi - lo) / 3.2));
  return std::min(
      1.0, Integrate(f, UniformBreaks(lo, hi, panels), kInnerRelTol, abs_tol, kInnerMaxPanels));
}

// ---- the chi/sqrt(df) mixing density, in u = log s ------------------------------------

// (e^{2u} - 1)/2 - u >= 0, without cancellation near u = 0.
double ExcessOfExp(double u) {
  if (std::abs(u) < 0.01) {
    const double u2 = u * u;
    // sum_{n>=2} 2^{n-1} u^n / n!
    return u2 * (1.0 + u * (2.0 / 3 +
                            u * (1.0 / 3 +
                                 u * (2.0 / 15 + u * (2.0 / 45 + u * (4.0 / 315 + u / 315.0))))));
  }
  return 0.5 * std::expm1(2.0 * u) - u;
}

// log of the peak (at u = 0) of the density of u = log S, df * S^2 ~ chi^2_df:
// g(u) = C e^{df u - df e^{2u}/2}, C = df^{df/2} / (Gamma(df/2) 2^{df/2-1}); log g(0) =
// log C - df/2 = 0.5 log(df/pi) - [lgamma(df/2) - Stirling(df/2)], formed without the
// cancellation of the large terms for large df.
double LogPeakDensity(double df) {
  const double x = 0.5 * df;
  double stirling_remainder;
  if (x >= 20.0) {
    const double ix = 1.0 / x;
    const double ix2 = ix * ix;
    stirling_remainder =
        ix * (1.0 / 12 - ix2 * (1.0 / 360 - ix2 * (1.0 / 1260 - ix2 * (1.0 / 1680))));
  } else {
    stirling_remainder = std::lgamma(x) - ((x - 0.5) * std::log(x) - x + 0.5 * kLog2Pi);
  }
  return 0.5 * (std::log(df) - kLogPi) - stirling_remainder;
}

// u where df * ExcessOfExp(u) = drop, on the side `sign` (-1 left, +1 right).
double LogDensityEdge(double df, double drop, double sign) {
  double lo = 0.0;
  double hi = sign;
  while (df * ExcessOfExp(hi) < drop) hi *= 2.0;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (mid == lo || mid == hi) break;
    if (df * ExcessOfExp(mid) < drop) {
      lo = mid;
    } else {
      hi = mid;
    }
  }
  return hi;
}

enum class Tail { kLower, kUpper };

bool IsInteger(double x) { return std::floor(x) == x; }

// Bonferroni: P(Q > q) <= sum over pairs P(|Z_i - Z_j|/S > q) = k(k-1)/2 * 2 P(T_df > q/sqrt 2).
double UpperTailBound(double q, double k, double df) {
  const double pairs = 0.5 * k * (k - 1.0);
  const double x = q * kInvSqrt2;
  double t_tail;
  if (std::isinf(df)) {
    t_tail = UpperPhi(x);
  } else {
    t_tail = boost::math::cdf(boost::math::complement(boost::math::students_t(df), x));
  }
  return std::min(1.0, 2.0 * pairs * t_tail);
}

Status CheckArguments(double q, double k, double df) {
  if (std::isnan(q)) return Status::InvalidArgument("q must not be NaN", "q");
  if (!std::isfinite(k) || !(k > 1.0)) {
    return Status::InvalidArgument("k must be a finite number > 1, got " + std::to_string(k), "k");
  }
  if (std::isnan(df) || !(df > 0.0)) {
    return Status::InvalidArgument("df must be > 0 (or +inf), got " + std::to_string(df), "df");
  }
  return Status::Ok();
}

double Evaluate(double q, double k, double df, Tail tail) {
  if (q <= 0.0) return tail == Tail::kLower ? 0.0 : 1.0;
  if (std::isinf(q)) return tail == Tail::kLower ? 1.0 : 0.0;
  // Upper tails far below double range: the bound is rigorous for integer k.
  double bound = 1.0;
  if (IsInteger(k)) {
    bound = UpperTailBound(q, k, df);
    if (bound < 1e-300) return tail == Tail::kLower ? 1.0 : 0.0;
    if (tail == Tail::kLower && bound < 1e-17) return 1.0;  // 1 - sf rounds to 1
  }
  // The upper tail is integrated to a relative accuracy; below it, an absolute one scaled
  // by the bound so that negligible inner integrals do not drive refinement.
  const double abs_tol = tail == Tail::kUpper ? 1e-16 * bound : 1e-300;
  auto inner = [k, tail](double w, double tol) {
    return tail == Tail::kLower ? RangeCdf(w, k, tol) : RangeSf(w, k, tol);
  };
  if (std::isinf(df)) return inner(q, abs_tol);

  // P = int g(u) W(q e^u) du, u = log s. Where the mass of the product sits depends on q
  // (tiny upper tails live far in g's left tail), so locate it first with a cheap proxy for
  // W whose log is within a few units of the truth:
  //   upper: 2 Q(w/sqrt 2) <= P(range > w) <= k(k-1) Q(w/sqrt 2);
  //   lower: P(range <= w) <= (1 - 2 Q(w/sqrt 2))^(k-1) (about right for small w).
  // The integral is then taken over the region where log(g * proxy) is within 50 of its
  // maximum (the rest is < e^-40 relative even allowing for the proxy's slack), scanning
  // g's representable range u in [far_lo, far_hi].
  const double log_peak = LogPeakDensity(df);
  const double far_lo = LogDensityEdge(df, 745.0, -1.0);
  const double far_hi = LogDensityEdge(df, 745.0, +1.0);
  auto log_product_proxy = [&](double u) {
    const double w = q * std::exp(u);
    const double upper_pair = UpperPhi(w * kInvSqrt2);  // P(Z_1 - Z_2 > w)
    double log_w;
    if (tail == Tail::kUpper) {
      log_w = std::log(std::min(1.0, 2.0 * upper_pair));
    } else {
      log_w = (k - 1.0) * std::log1p(-2.0 * upper_pair);
    }
    return -df * ExcessOfExp(u) + log_w;
  };
  // Scan 1: the region where the proxy product is within 50 of its maximum.
  constexpr int kScan = 256;
  auto scan_region = [&](double a, double b, std::array<double, kScan + 1>& values) {
    double best = -std::numeric_limits<double>::infinity();
    for (int i = 0; i <= kScan; ++i) {
      values[static_cast<std::size_t>(i)] = log_product_proxy(a + (b - a) * i / kScan);
      best = std::max(best, values[static_cast<std::size_t>(i)]);
    }
    return best;
  };
  std::array<double, kScan + 1> scan{};
  double best = scan_region(far_lo, far_hi, scan);
  int first = kScan, last = 0;
  for (int i = 0; i <= kScan; ++i) {
    if (scan[static_cast<std::size_t>(i)] >= best - 50.0) {
      first = std::min(first, i);
      last = std::max(last, i);
    }
  }
  // One scan step of margin on each side (the threshold may be crossed between samples).
  first = std::max(0, first - 1);
  last = std::min(kScan, last + 1);
  const double lo = far_lo + (far_hi - far_lo) * first / kScan;
  const double hi = far_lo + (far_hi - far_lo) * last / kScan;
  // Scan 2: breakpoints at fixed fractions of the proxy's mass over [lo, hi], so the panels
  // follow the product's shape (a few wide panels in the tails, narrow ones at the bulk).
  best = scan_region(lo, hi, scan);
  std::array<double, kScan + 1> mass{};
  for (int i = 1; i <= kScan; ++i) {
    const auto j = static_cast<std::size_t>(i);
    mass[j] = mass[j - 1] + 0.5 * (std::exp(scan[j - 1] - best) + std::exp(scan[j] - best));
  }
  static constexpr std::array<double, 11> kFractions = {1e-10, 1e-5, 0.005, 0.05,     0.2,      0.5,
                                                        0.8,   0.95, 0.995, 1 - 1e-5, 1 - 1e-10};
  std::vector<double> breaks = {lo};
  std::size_t j = 1;
  for (double fraction : kFractions) {
    const double target = fraction * mass[kScan];
    while (j < kScan && mass[j] < target) ++j;
    const double u = lo + (hi - lo) * static_cast<double>(j) / kScan;
    if (u > breaks.back() && u < hi) breaks.push_back(u);
  }
  breaks.push_back(hi);

  // The proxy overestimates P by at most ~k^2 (its slack), so 1e-3 * rel_tol * scale is a
  // safe absolute accuracy for the inner integrals: their errors enter P weighted by g,
  // whose integral is 1. It stops refinement where the inner value is negligible (e.g.
  // W(w) for tiny w, whose relative accuracy is limited by Phi(z) - Phi(z - w)).
  const double scale =
      std::exp(log_peak + best) * mass[kScan] * (hi - lo) / static_cast<double>(kScan);
  const double inner_abs_tol = std::max(abs_tol, 1e-3 * kOuterRelTol * scale);
  auto outer = [&](double u) {
    const double log_g = log_peak - df * ExcessOfExp(u);
    if (log_g < -745.0) return 0.0;
    return std::exp(log_g) * inner(q * std::exp(u), inner_abs_tol);
  };
  const double p = Integrate(outer, breaks, kOuterRelTol, abs_tol, kOuterMaxPanels);
  return std::clamp(p, 0.0, 1.0);
}

}  // namespace

Result<double> StudentizedRangeCdf(double q, double k, double df) {
  if (Status s = CheckArguments(q, k, df); !s.ok()) return Unexpected(std::move(s));
  return Evaluate(q, k, df, Tail::kLower);
}

Result<double> StudentizedRangeSf(double q, double k, double df) {
  if (Status s = CheckArguments(q, k, df); !s.ok()) return Unexpected(std::move(s));
  return Evaluate(q, k, df, Tail::kUpper);
}

}  // namespace smiled
