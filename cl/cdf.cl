// cdf.cl: building the CDF table of many distributions, and sampling it (launchers in
// aic_cl/cdf.py; the conventions are in cdf.h).
//
// Two builds with the same arithmetic (blocks of B entries, see cdf.h):
//   cdf_build_rows   one work-group per row (1-D, local size L <= CDF_WG_MAX, 8 L B >= n):
//                    work-item t owns the 8 consecutive blocks 8t .. 8t+7 and sums them in
//                    lockstep (eight independent sequential sums, so the adds are not
//                    one latency chain); one work-item scans the 8 L block sums
//                    sequentially in local memory; then every work-item rescans its blocks
//                    (the row is still in cache) and writes pdf and cdf.
//   cdf_block_sums / cdf_block_offsets / cdf_block_write
//                    the same in three launches, 2-D (block, row), one block per work-item,
//                    for a few long rows whose blocks must spread over every compute unit.
// cdf_sample draws one entry per sample: index[i] = cdf_search(row[i], u[i]), pdf from the
// stored pdf; -1 and 0 for a flagged zero row or a row index out of range.
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF
#include "cdf.h"

#define CDF_WG_MAX 256  // aic_cl.cdf.WG_MAX

// Sequential sum in double of the cleaned weights row[lo, hi); ORs invalid entries into *bad.
inline double cdf_block_sum(__global const float *restrict row, int lo, int hi, int *bad)
{
    double s = 0.0;
    int b = 0;
    for (int j = lo; j < hi; ++j) {
        const float x = row[j];
        b |= cdf_weight_invalid(x);
        s += (double)cdf_clean_weight(x);
    }
    *bad |= b;
    return s;
}

// Writes pdf and cdf of row[lo, hi), the block's prefixes starting from off (same order as
// cdf_block_sum, so the block's last prefix is off + its sum exactly).
inline void cdf_block_store(__global const float *restrict row, int lo, int hi, double off, double inv,
                            __global float *restrict pdf, __global float *restrict cdf)
{
    double s = 0.0;
    for (int j = lo; j < hi; ++j) {
        const double c = (double)cdf_clean_weight(row[j]);
        s += c;
        pdf[j] = (float)(c * inv);
        cdf[j] = (float)((off + s) * inv);
    }
}

inline void cdf_store_row_stats(int r, double m, int bad, __global double *restrict mass,
                                __global float *restrict mass32, __global uchar *restrict flags)
{
    mass[r] = m;
    mass32[r] = (float)m;
    flags[r] = (uchar)((m > 0.0 ? 0 : CDF_ZERO_MASS) | (bad ? CDF_INVALID : 0));
}

// Work-item t's tile in cdf_build_rows: CDF_LANES blocks of B entries from lo, entry j of
// block k at row[lo + k B + j].  The blocks are summed in lockstep, lane k in s[k]: scalars
// in a private array, fully unrolled so that they live in registers.  Not a double8: a
// 64-byte vector passed to or returned from a function (convert_double8, vload8, an inline
// helper) changes the calling convention on CPUs without AVX-512, and the compiler says so
// in the build log.  No vector wider than 16 bytes appears in cl/ (tests/test_kernel_builds.py).
#define CDF_LANES 8

__kernel void cdf_build_rows(const int n, const int block, __global const float *restrict w,
                             __global float *restrict pdf, __global float *restrict cdf,
                             __global double *restrict mass, __global float *restrict mass32,
                             __global uchar *restrict flags)
{
    __local double part[CDF_LANES * CDF_WG_MAX];
    __local int part_bad[CDF_WG_MAX];
    __local double row_inv;
    const int r = get_group_id(0);
    const int t = get_local_id(0);
    const int nt = get_local_size(0);
    const size_t base = (size_t)r * n;
    __global const float *row = w + base;
    const int lo = CDF_LANES * t * block;  // first entry of the work-item's tile of CDF_LANES blocks
    const int full = lo + CDF_LANES * block <= n;

    int bad = 0;
    if (full) {
        double s[CDF_LANES];
        int b = 0;
#pragma unroll
        for (int k = 0; k < CDF_LANES; ++k)
            s[k] = 0.0;
        for (int j = 0; j < block; ++j) {
#pragma unroll
            for (int k = 0; k < CDF_LANES; ++k) {
                const float x = row[lo + k * block + j];
                b |= cdf_weight_invalid(x);
                s[k] += (double)cdf_clean_weight(x);
            }
        }
#pragma unroll
        for (int k = 0; k < CDF_LANES; ++k)
            part[CDF_LANES * t + k] = s[k];
        bad = b;
    } else {  // the row's last, partial tile (or past the end)
        for (int k = 0; k < CDF_LANES; ++k) {
            const int l = min(lo + k * block, n);
            part[CDF_LANES * t + k] = cdf_block_sum(row, l, min(l + block, n), &bad);
        }
    }
    part_bad[t] = bad;
    barrier(CLK_LOCAL_MEM_FENCE);
    if (t == 0) {
        double off = 0.0;
        int any_bad = 0;
        for (int k = 0; k < CDF_LANES * nt; ++k) {
            const double v = part[k];
            part[k] = off;
            off += v;
        }
        for (int k = 0; k < nt; ++k)
            any_bad |= part_bad[k];
        cdf_store_row_stats(r, off, any_bad, mass, mass32, flags);
        row_inv = off > 0.0 ? 1.0 / off : 0.0;  // zero row: pdf and cdf 0, never divided by
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    const double inv = row_inv;
    __global float *pr = pdf + base, *cr = cdf + base;
    if (full) {
        double off[CDF_LANES], s[CDF_LANES];
#pragma unroll
        for (int k = 0; k < CDF_LANES; ++k) {
            off[k] = part[CDF_LANES * t + k];
            s[k] = 0.0;
        }
        for (int j = 0; j < block; ++j) {
#pragma unroll
            for (int k = 0; k < CDF_LANES; ++k) {
                const int e = lo + k * block + j;
                const double c = (double)cdf_clean_weight(row[e]);
                s[k] += c;
                pr[e] = (float)(c * inv);
                cr[e] = (float)((off[k] + s[k]) * inv);
            }
        }
    } else {
        for (int k = 0; k < CDF_LANES; ++k) {
            const int l = min(lo + k * block, n);
            cdf_block_store(row, l, min(l + block, n), part[CDF_LANES * t + k], inv, pr, cr);
        }
    }
}

// bsum[r * nb + b] = sum of block b of row r; bbad likewise (any invalid entry).
__kernel void cdf_block_sums(const int n, const int block, const int nb, __global const float *restrict w,
                             __global double *restrict bsum, __global uchar *restrict bbad)
{
    const int b = get_global_id(0);
    const int r = get_global_id(1);
    if (b >= nb)
        return;
    const int lo = min(b * block, n), hi = min(lo + block, n);
    int bad = 0;
    bsum[(size_t)r * nb + b] = cdf_block_sum(w + (size_t)r * n, lo, hi, &bad);
    bbad[(size_t)r * nb + b] = (uchar)bad;
}

// In place: bsum[r * nb + b] -> off_b (exclusive sequential scan); the row's mass and flags.
__kernel void cdf_block_offsets(const int rows, const int nb, __global double *restrict bsum,
                                __global const uchar *restrict bbad, __global double *restrict mass,
                                __global float *restrict mass32, __global uchar *restrict flags)
{
    const int r = get_global_id(0);
    if (r >= rows)
        return;
    __global double *s = bsum + (size_t)r * nb;
    __global const uchar *bb = bbad + (size_t)r * nb;
    double off = 0.0;
    int bad = 0;
    for (int b = 0; b < nb; ++b) {
        const double v = s[b];
        s[b] = off;
        off += v;
        bad |= bb[b];
    }
    cdf_store_row_stats(r, off, bad, mass, mass32, flags);
}

__kernel void cdf_block_write(const int n, const int block, const int nb, __global const float *restrict w,
                              __global const double *restrict boff, __global const double *restrict mass,
                              __global float *restrict pdf, __global float *restrict cdf)
{
    const int b = get_global_id(0);
    const int r = get_global_id(1);
    if (b >= nb)
        return;
    const double m = mass[r];
    const double inv = m > 0.0 ? 1.0 / m : 0.0;
    const size_t base = (size_t)r * n;
    const int lo = min(b * block, n), hi = min(lo + block, n);
    cdf_block_store(w + base, lo, hi, boff[(size_t)r * nb + b], inv, pdf + base, cdf + base);
}

__kernel void cdf_sample(const int rows, const int n, __global const float *restrict cdf,
                         __global const float *restrict pdf, __global const int *restrict guide, const int g,
                         __global const uchar *restrict flags,
                         const int count, __global const int *restrict row, __global const float *restrict u,
                         __global int *restrict index, __global float *restrict pdf_out)
{
    const int i = get_global_id(0);
    if (i >= count)
        return;
    const int r = row[i];
    if (r < 0 || r >= rows || (flags[r] & CDF_ZERO_MASS)) {
        index[i] = -1;
        pdf_out[i] = 0.0f;
        return;
    }
    const size_t base = (size_t)r * n;
    const int k = cdf_search_guided(cdf + base, guide + (size_t)r * g, g, n, u[i]);
    index[i] = k;
    pdf_out[i] = pdf[base + k];
}

// Guide tables: guide[r * g + k] = cdf_search(cdf row r, k / g), g a power of two.
// Index space (1-D): one work-item per row r in [0, rows).  The answers are non-decreasing
// in k, so one walk along the row gives them all: n + g steps instead of g searches of
// log2(n) probes each, the same indices.
__kernel void cdf_guide(const int rows, const int n, const int g, __global const float *restrict cdf,
                        __global int *restrict guide)
{
    const int r = get_global_id(0);
    if (r >= rows)
        return;
    __global const float *row = cdf + (size_t)r * n;
    __global int *out = guide + (size_t)r * g;
    int i = 0;
    for (int k = 0; k < g; ++k) {
        const float u = cdf_clamp_u((float)k / (float)g);
        while (i < n && row[i] <= u)  // cdf_upper_bound: the first i with cdf[i] > u
            ++i;
        out[k] = min(i, n - 1);
    }
}

// The 16-bit table of the rows of w (cdf.h, "The 16-bit table"), in two launches:
//   cdf16_blocks   2-D (block b, row r): block b's fine values, written to
//                  fine[(r * nb + b) * CDF16_BLOCK + e], its weight sum bsum[r * nb + b]
//                  (double, sequential) and bbad (any invalid entry);
//   cdf16_coarse   1-D (row r): the coarse values over the block sums, the row's mass (their
//                  sequential sum) and flags, as cdf_block_offsets.
// Both levels round cumulatively: floor(y + 0.5) with y = (ONE - K) * (P / P_last), each
// operation its own statement (FP_CONTRACT is off as well), so the numpy twin's float64
// steps give the same integers.
inline uint cdf16_round(const double one_less_k, const double pre, const double last, const int count)
{
    const double t = pre / last;
    const double y = one_less_k * t;
    return (uint)count + (uint)floor(y + 0.5);
}

__kernel void cdf16_blocks(const int n, const int nb, __global const float *restrict w,
                           __global ushort *restrict fine, __global double *restrict bsum,
                           __global uchar *restrict bbad)
{
    const int b = get_global_id(0);
    const int r = get_global_id(1);
    if (b >= nb)
        return;
    __global const float *row = w + (size_t)r * n;
    __global ushort *out = fine + ((size_t)r * nb + b) * CDF16_BLOCK;
    const int lo = b * CDF16_BLOCK, hi = min(lo + CDF16_BLOCK, n);
    // Sum the block's cleaned weights, count those > 0
    double s = 0.0;
    int k = 0, bad = 0;
    for (int j = lo; j < hi; ++j) {
        const float x = row[j];
        const float c = cdf_clean_weight(x);
        bad |= cdf_weight_invalid(x);
        s += (double)c;
        k += c > 0.0f;
    }
    // Round the prefix sums (the same sums again: pre == s from the last weight > 0 on)
    const double one_less_k = (double)(CDF16_FINE_ONE - (uint)k);
    double pre = 0.0;
    int count = 0;
    for (int e = 0; e < CDF16_BLOCK; ++e) {
        const float c = lo + e < hi ? cdf_clean_weight(row[lo + e]) : 0.0f;
        pre += (double)c;
        count += c > 0.0f;
        out[e] = s > 0.0 ? (ushort)cdf16_round(one_less_k, pre, s, count) : (ushort)0;
    }
    bsum[(size_t)r * nb + b] = s;
    bbad[(size_t)r * nb + b] = (uchar)bad;
}

__kernel void cdf16_coarse(const int rows, const int nb, __global const double *restrict bsum,
                           __global const uchar *restrict bbad, __global uint *restrict coarse,
                           __global double *restrict mass, __global uchar *restrict flags)
{
    const int r = get_global_id(0);
    if (r >= rows)
        return;
    __global const double *s = bsum + (size_t)r * nb;
    __global const uchar *bb = bbad + (size_t)r * nb;
    __global uint *out = coarse + (size_t)r * nb;
    double m = 0.0;
    int k = 0, bad = 0;
    for (int b = 0; b < nb; ++b) {
        m += s[b];
        k += s[b] > 0.0;
        bad |= bb[b];
    }
    const double one_less_k = (double)(CDF16_COARSE_ONE - (uint)k);
    double pre = 0.0;
    int count = 0;
    for (int b = 0; b < nb; ++b) {
        pre += s[b];
        count += s[b] > 0.0;
        out[b] = m > 0.0 ? cdf16_round(one_less_k, pre, m, count) : 0u;
    }
    mass[r] = m;
    flags[r] = (uchar)((bad ? CDF_INVALID : 0) | (m > 0.0 ? 0 : CDF_ZERO_MASS));
}
