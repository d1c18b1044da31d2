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

// The same search as cdf_search, written for SIMD (AIC_SEARCH_FIXED): no guide table, and a
// branch-free binary search whose trip count, ceil(log2 n), is the same for every row and
// every u.  The answer lies in [base, base + len] throughout; each step keeps the upper half
// when its first entry is <= u (a select, not a branch).
inline int cdf_search_fixed_strided(__global const float *cdf, const int stride, const int n, float u)
{
    u = cdf_clamp_u(u);
    int base = 0;
    for (int len = n; len > 1;) {
        const int h = len >> 1;
        base = cdf[(size_t)(base + h - 1) * stride] <= u ? base + h : base;
        len -= h;
    }
    return aic_min(base + (cdf[(size_t)base * stride] <= u ? 1 : 0), n - 1);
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

// The 16-bit table (AIC_TABLE16; aic_cl/cdf_table.py: Table16, built by cl/cdf.cl: cdf16_blocks
// and cdf16_coarse).  A row of n entries is cut into nb = ceil(n / CDF16_BLOCK) blocks:
//   coarse[b]  uint CDF over the blocks, integer steps summing to CDF16_COARSE_ONE (2^24)
//   fine[j]    ushort CDF within j's block, integer steps summing to CDF16_FINE_ONE (2^15)
//              (entries past n pad the last block with zero steps)
// Each level is the cumulative rounding of its weights with a floor: with K entries of
// weight > 0 in a block (blocks of mass > 0 in a row) and prefix sums P in double,
//   value = (entries > 0 so far) + floor((ONE - K) * (P / P_last) + 0.5)
// so an entry of weight > 0 has a step >= 1, one of weight 0 a step of 0, and the last value
// is ONE.  A draw takes xc = word_c >> 8 and xf = word_f >> 17 (uniform integers on
// [0, 2^24) and [0, 2^15), from two independent random words), the block b with
// coarse[b] > xc first, then the entry with fine[j] > xf first: it returns j with probability
//   P(j) = step_c(b) * step_f(j) / 2^39    exactly,
// which cdf16_pdf returns rounded once to float32 (the steps are exact in float32).
#define CDF16_BLOCK 64
#define CDF16_BLOCK_LOG2 6
#define CDF16_COARSE_ONE 16777216u
#define CDF16_FINE_ONE 32768u

// The entry drawn from a row with mass (coarse, fine: the row's nb and nb * CDF16_BLOCK
// values): fixed trip counts, ceil(log2 nb) and CDF16_BLOCK_LOG2, selects rather than branches.
inline int cdf16_search(__global const uint *coarse, __global const ushort *fine, const int nb, const uint wc,
                        const uint wf)
{
    const uint xc = wc >> 8, xf = wf >> 17;
    // Find the block: the first coarse[b] > xc (coarse[nb - 1] = 2^24 > xc)
    int b = 0;
    for (int len = nb; len > 1;) {
        const int h = len >> 1;
        b = coarse[b + h - 1] <= xc ? b + h : b;
        len -= h;
    }
    b = aic_min(b + (coarse[b] <= xc ? 1 : 0), nb - 1);
    // Find the entry within it: the first fine[e] > xf (the block's last value is 2^15 > xf)
    __global const ushort *f = fine + (size_t)b * CDF16_BLOCK;
    int e = 0;
    for (int h = CDF16_BLOCK / 2; h > 0; h >>= 1)
        e += (uint)f[e + h - 1] <= xf ? h : 0;
    return b * CDF16_BLOCK + e;
}

// P(j) of cdf16_search on this row, rounded once to float32 (0 for an entry of weight 0).
inline float cdf16_pdf(__global const uint *coarse, __global const ushort *fine, const int j)
{
    const int b = j >> CDF16_BLOCK_LOG2;
    const int first_b = b == 0, first_e = (j & (CDF16_BLOCK - 1)) == 0;
    const uint cs = coarse[b] - (first_b ? 0u : coarse[b - 1 + first_b]);
    const uint fs = (uint)fine[j] - (first_e ? 0u : (uint)fine[j - 1 + first_e]);
    return (float)cs * (float)fs * 0x1p-39f;
}

#endif
