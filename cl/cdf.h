// cdf.h: many discrete distributions in one flat buffer, and sampling them.
//
// Conventions (written once here; aic_cl/cdf.py documents the same in Python):
//   A table holds `rows` distributions over n entries (VPLs), row-major, row r at r * n.
//   w      (rows, n) float32 weights as given.  An entry that is NaN, +-Inf or negative
//          is invalid: it is treated as 0 (its pdf and cdf step are 0) and its row is
//          flagged CDF_INVALID; nothing of it reaches any other entry or row.  -0 is 0.
//   c      the cleaned weights (invalid -> 0), converted to double.
//   prefix inclusive prefix sums of c, accumulated in double, in blocks of B entries:
//            s_k    = c_b0 + ... + c_k           sequential within block b (first entry b0)
//            off_b  = off_{b-1} + s_last(b-1),   off_0 = 0 (sequential over blocks)
//            prefix = off_b + s_k
//          B = n (one block) is the plain sequential sum; the launcher says which B it used.
//   mass   off_last + s_last(last block): the prefix of the row's last entry, so every
//          entry at or after the last non-zero weight has prefix == mass exactly.
//   pdf    (float)(c * (1.0 / mass))       normalised weights (double, rounded once)
//   cdf    (float)(prefix * (1.0 / mass))  non-decreasing; the last entry of a non-zero row,
//          and every entry at or after its last non-zero weight, is exactly 1.0f; an entry
//          with zero weight has cdf[i] == cdf[i-1] (== 0 before the first weight).
//   flags  uchar per row: 0 ok; CDF_ZERO_MASS (1): every cleaned weight is 0 (legitimate,
//          e.g. every VPL occluded): pdf and cdf are all 0, the row is never divided by
//          and must never be sampled; CDF_INVALID (2): the row had invalid entries.
//   The pdf that goes with a sample of a built table (cdf_sample) is its stored pdf; the
//   sampler's tables (aic_cl/cdf_table.py: CdfTable) store no pdf and use the CDF step
//   instead (the strided searches at the end of this file).
//
// Sampling (cdf_search): u is clamped into [0, 1 - 2^-24] (NaN -> 0); the result is the
// smallest i with cdf[i] > u (upper bound: u == cdf[i] goes to i + 1), clamped to
// [0, n - 1] as pbrt-v4's FindInterval.  Since cdf[i] > u >= cdf[i-1] (or u >= 0 for
// i = 0), the entry found always has a non-zero weight when the row is not flagged zero.
#ifndef AIC_CDF_H
#define AIC_CDF_H

#include "fmath.h"

#define CDF_ZERO_MASS 1
#define CDF_INVALID 2
#define CDF_U_MAX 0x1.fffffep-1f

// 1 when the float32 weight is NaN, +-Inf or negative (-0 is valid); on the bits.
inline int cdf_weight_invalid(float w)
{
    const uint b = as_uint(w);
    return (b >= 0x7f800000u) & (b != 0x80000000u);
}

// The cleaned weight: the weight when it is finite and >= +0, else 0 (invalid entries, -0).
inline float cdf_clean_weight(float w)
{
    return as_uint(w) <= 0x7f7fffffu ? w : 0.0f;
}

inline float cdf_clamp_u(float u)
{
    return (u >= 0.0f) ? aic_fmin(u, CDF_U_MAX) : 0.0f;  // also NaN -> 0
}

// The searches over a row whose entries lie `stride` floats apart (stride 1: a row-major
// table; stride T: the interleaved tables of aic_cl/cdf_table.py: CdfTable, a cache point's T rows
// side by side, entry j of row (r, t) at cdf[(r * n + j) * T + t]).

// Smallest i in [lo, lo + len) with cdf[i * stride] > u, or lo + len when there is none
// (binary search over a non-decreasing range).
inline int cdf_upper_bound_strided(__global const float *cdf, const int stride, int lo, int len, float u)
{
    while (len > 0) {
        const int h = len >> 1;
        if (cdf[(size_t)(lo + h) * stride] <= u) {
            lo += h + 1;
            len -= h + 1;
        } else {
            len = h;
        }
    }
    return lo;
}

inline int cdf_upper_bound(__global const float *cdf, int lo, int len, float u)
{
    return cdf_upper_bound_strided(cdf, 1, lo, len, u);
}

// Smallest i in [0, n) with cdf[i] > u, u clamped into [0, 1 - 2^-24]; n - 1 when there is
// none (a zero row: the caller checks the row's flags first).  n >= 1.
inline int cdf_search(__global const float *cdf, int n, float u)
{
    return aic_min(cdf_upper_bound(cdf, 0, n, cdf_clamp_u(u)), n - 1);
}

// The same search, narrowed by the row's guide table (Chen and Asau's cutpoints): with
// G a power of two, guide[k] = cdf_search(k / G) for k < G.  For u in [k/G, (k+1)/G) the
// answer lies in [guide[k], guide[k+1]] (in [guide[G-1], n-1] for the last bucket), so the
// result is exactly cdf_search's, in about log2(n / G) steps instead of log2(n).
inline int cdf_search_guided_strided(__global const float *cdf, const int stride, __global const int *guide, int g,
                                     int n, float u)
{
    u = cdf_clamp_u(u);
    const int k = aic_min((int)(u * (float)g), g - 1);  // exact: g is a power of two
    const int lo = guide[k];
    const int hi = (k + 1 < g) ? guide[k + 1] : n - 1;
    return aic_min(cdf_upper_bound_strided(cdf, stride, lo, hi - lo, u), n - 1);
}

inline int cdf_search_guided(__global const float *cdf, __global const int *guide, int g, int n, float u)
{
    return cdf_search_guided_strided(cdf, 1, guide, g, n, u);
}

// One draw from a row that is not flagged CDF_ZERO_MASS: the entry, and its stored pdf in *pdf_out.
inline int cdf_sample_row(__global const float *cdf, __global const float *pdf, int n, float u, float *pdf_out)
{
    const int k = cdf_search(cdf, n, u);
    *pdf_out = pdf[k];
    return k;
}

// The probability that a search with u uniform on [0, 1) returns entry j: its CDF step,
// cdf[j] - cdf[j-1] in float32 (cdf[-1] = 0).  `at` points at entry j of the row.
inline float cdf_step_strided(__global const float *at, const int stride, const int j)
{
    return j > 0 ? at[0] - at[-stride] : at[0];
}

#endif
