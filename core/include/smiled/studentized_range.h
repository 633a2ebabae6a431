// smiled/studentized_range.h — the studentized range distribution Q_{k,df}, our own
// implementation (no library provides it in C++).
//
// Q = (max_i Z_i - min_i Z_i) / S for k independent standard normals Z_i and an independent
// S with df * S^2 ~ chi^2_df (S = 1 when df is infinite). Its upper tail gives the adjusted
// p-values of Tukey-Kramer and Games-Howell (smiled/stats.h).
//
// Method (the integrals of Copenhaver & Holland 1988 / Lund & Lund 1983, AS 190):
//   W_k(w)  = P(range of k normals < w) = k * int phi(z) [Phi(z) - Phi(z - w)]^(k-1) dz
//   1 - W_k = k * int phi(z) { Phi(z)^(k-1) - [Phi(z) - Phi(z - w)]^(k-1) } dz
//   P(Q < q) = int_0^inf f_df(s) W_k(q s) ds,  f_df(s) = df^(df/2) s^(df-1) e^(-df s^2/2) /
//                                                        (Gamma(df/2) 2^(df/2 - 1))
// Both tails are integrated directly (the upper tail is not 1 - cdf), with the difference
// inside the braces formed as -expm1((k-1) log1p(-b/a)) * a^(k-1), so tiny upper tails keep
// their relative accuracy (SciPy 1.10 returns 1 - cdf, which is 0 below ~1e-11). The
// integrals use globally adaptive Gauss-Kronrod (21-point) quadrature, the outer one in
// u = log s over the whole range where the chi density is representable. Target accuracy:
// ~1e-11 relative; a Bonferroni bound C(k,2) * 2 * P(t_df > q/sqrt 2) short-cuts upper tails
// below 1e-300 to 0.
//
// Finite df is always integrated exactly. (SciPy switches to the infinite-df formula at
// df >= 100000; at df = 1e5, q = 5, k = 4 the two differ by 4e-4 relative.)
//
// Thread-safety: reentrant.
#ifndef SMILED_STUDENTIZED_RANGE_H_
#define SMILED_STUDENTIZED_RANGE_H_

#include "smiled/status.h"

namespace smiled {

// P(Q_{k,df} <= q). k > 1 (real; the number of means), df > 0 or +infinity, q any non-NaN
// (q <= 0 gives 0, q = +inf gives 1). Errors (InvalidArgument): NaN arguments, k <= 1 or
// not finite, df <= 0 or NaN.
Result<double> StudentizedRangeCdf(double q, double k, double df);

// P(Q_{k,df} > q), computed directly (not as 1 - cdf). Same arguments and errors.
Result<double> StudentizedRangeSf(double q, double k, double df);

}  // namespace smiled

#endif  // SMILED_STUDENTIZED_RANGE_H_
