// sample.cl: draw VPLs for receivers from mixtures of cached distributions, weight them by
// multiple importance sampling, and sum the visible estimates (launchers in aic_cl/sample.py).
//
// Tables: one distribution over the nv VPLs per row, row = cache point * AIC_T + technique,
// interleaved (aic_cl/cdf_table.py: CdfTable): entry j of row (r, t) at
// cdf[(r * nv + j) * T + t], cl/cdf.h conventions; flagged rows (zero mass) are never
// sampled.  The pdf of entry j is its CDF step cdf[j] - cdf[j-1], the probability that the
// search draws j.  Each receiver i names AIC_M cache points rec[i * M + k] (-1: none) with
// weights recw[i * M + k].  Receivers, VPLs and the mixture are the argument lists
// RECEIVER_ARGS, VPL_ARGS and MIXTURE_ARGS of cl/args.h.
//
// Index space of sample_vpls (1-D): one work-item per receiver i = i0 + ii, ii in
// [0, count) (a tile of the receivers), looping over its samples s in [0, samples) (global
// sample index base + s); the per-receiver mixture weights are computed once.
//   out_j[ii * samples + s]    the VPL drawn, or -1 when the sample carries no estimate
//   out_e[3 * (ii * samples + s) + c]   its unoccluded estimate C_ij * weight / pdf (RGB)
//
// One-sample MIS over techniques t (probability c_t, renormalised over the techniques
// with a non-zero mixture at this receiver).  Technique t's mixture at the receiver is
//   p_t(j) = sum_k w'_tk pdf[rec_k, t](j),  w'_tk = w_k [row (rec_k, t) not flagged] / sum
// A sample drawn with t gets
//   alpha-max (default): 1 / (c_t p_t(j)) if t = argmax_s alpha_s c_s p_s(j) (ties: lowest s), else 0
//     (the max heuristic compares sample densities c_s p_s, as n_s p_s in Veach's form)
//   balance (AIC_MIS_BALANCE): 1 / sum_s c_s p_s(j)
// Both are unbiased wherever some technique can draw j.  With AIC_T = 1 (uniform, and the cache
// methods' mixture sampler, whose one row per cache point is already the fractions' mixture of
// its techniques, aic_cl/cache/distributions.py: alpha_max_mixture) both are 1 / p_0(j): one
// search and AIC_M step reads per sample.
//
// want_rays != 0: the kernel also writes each sample's shadow ray, exactly the ray
// sample_rays (cl/rays.cl) would write for out_j (cl/rays.h: from origin[i], the receivers'
// ray origins, to target[j], eps short; tfar = -1 where out_j = -1), so a pass needs no
// separate ray kernel and no round trip of out_j.  want_rays == 0: those buffers are not read.
// The table (cl/args.h: TABLE_ARGS): float32 CDFs searched with their guide tables, or by a
// fixed-trip search of the whole row under AIC_SEARCH_FIXED (cl/cdf.h: the same entry); or,
// under AIC_TABLE16 (AIC_T = 1), the 16-bit two-level table, whose search takes u.z's random
// word for the block and the fourth word for the entry and whose pdf is cdf16_pdf.
//
// The estimate's contribution is contrib_lum's (cl/contrib.cl), glossy lobes included under
// AIC_GLOSSY (cl/geometry.h: VPL_WEIGHT, RECEIVER_BRDF) and the receiver's VPL depth limit
// under AIC_DEPTH_LIMIT (DEPTH_CUT); a glossy build drops draws that fall outside both lobes,
// and every build draws past the depth limit (out_j = -1: no shadow ray).
#include "args.h"
#include "geometry.h"
#include "rng.h"
#include "cdf.h"
#include "rays.h"

#ifndef AIC_M
#define AIC_M 1
#endif
#ifndef AIC_T
#define AIC_T 1
#endif

// The table's entries and the entries of one row (cl/args.h: TABLE_ARGS)
#ifdef AIC_TABLE16
#if AIC_T != 1
#error "the 16-bit table holds one technique per cache point"
#endif
#define TABLE_T ushort
#define ROW_ENTRIES ((size_t)nblocks * CDF16_BLOCK)
#else
#define TABLE_T float
#define ROW_ENTRIES ((size_t)nv)
#endif

__kernel void sample_vpls(
    const int i0, const int count, const int samples, const uint base, const uint seed,
    RECEIVER_ARGS, VPL_ARGS, MIXTURE_ARGS,
    __global int *restrict out_j, __global float *restrict out_e,
    const int want_rays, const float eps, __global const float *restrict origin, __global const float *restrict target,
    __global float *restrict ray_org, __global float *restrict ray_dir, __global float *restrict ray_tfar
    RAY_END_ARGS)
{
    const int ii = get_global_id(0);
    if (ii >= count)
        return;
    const int i = i0 + ii;

    // Mixture weights of each technique over this receiver's cache points
    int r[AIC_M];
    float wt[AIC_T][AIC_M];
    float c[AIC_T];
    float csum = 0.0f;
    // each cache point's interleaved rows: cache point r lives in bank r / bank_cache_points (CdfTable)
    __global const TABLE_T *tab[AIC_M];
    for (int k = 0; k < AIC_M; ++k) {
        r[k] = rec[i * AIC_M + k];
        const int b = r[k] >= 0 ? r[k] / bank_cache_points : 0;
        __global const TABLE_T *bank = b == 0 ? bank0 : b == 1 ? bank1 : b == 2 ? bank2 : bank3;
        tab[k] = bank + (size_t)(r[k] >= 0 ? r[k] - b * bank_cache_points : 0) * ROW_ENTRIES * AIC_T;
    }
    for (int t = 0; t < AIC_T; ++t) {
        float sum = 0.0f;
        for (int k = 0; k < AIC_M; ++k) {
            float w = (r[k] >= 0 && row_flags[r[k] * AIC_T + t] == 0) ? recw[i * AIC_M + k] : 0.0f;
            wt[t][k] = w;
            sum += w;
        }
        // sum > 0 guards the division; techniques without any usable row get c_t = 0
        for (int k = 0; k < AIC_M; ++k)
            wt[t][k] = sum > 0.0f ? wt[t][k] / sum : 0.0f;
        c[t] = sum > 0.0f ? tech_frac[t] : 0.0f;
        csum += c[t];
    }
    const float3 p_i = (float3)(px[i], py[i], pz[i]);
    const float3 n_i = (float3)(nx[i], ny[i], nz[i]);
    const float3 a_i = want_rays ? load3(origin, (size_t)i) : (float3)(0.0f);
    uint words[4][8];
    for (int s = 0; s < samples; ++s) {
    const size_t o = (size_t)ii * samples + s;
    out_j[o] = -1;
    out_e[3 * o + 0] = 0.0f;
    out_e[3 * o + 1] = 0.0f;
    out_e[3 * o + 2] = 0.0f;
    if (want_rays)  // no ray unless a VPL is drawn below (sample_rays' ray for j = -1)
        write_ray(o, a_i, RAY_END((size_t)0, a_i), eps, 0, ray_org, ray_dir, ray_tfar);
    if (!(csum > 0.0f))
        continue;  // no cache point at all: the caller gives such receivers a table of their own

    // Pick a technique, a cache point, then a VPL by CDF search (csum > 0 from here on).  The
    // random words of samples s .. s + 7 come from one rng_words8 (cl/rng.h: the same words
    // as rng_uniform4's one at a time)
    if ((s & 7) == 0) {
        rng_words8(seed, pixel[i], base + (uint)s, 0u, words);
    }
    const float4 u = (float4)(uniform_from_bits(words[0][s & 7]), uniform_from_bits(words[1][s & 7]),
                              uniform_from_bits(words[2][s & 7]), uniform_from_bits(words[3][s & 7]));
    int t = AIC_T - 1;
    float acc = 0.0f;
    for (int q = 0; q < AIC_T; ++q) {
        acc += c[q] / csum;
        if (u.x < acc && c[q] > 0.0f) { t = q; break; }
    }
    while (c[t] == 0.0f)  // rounding of acc near 1: take the last usable technique
        --t;
    int k = AIC_M - 1;
    acc = 0.0f;
    for (int q = 0; q < AIC_M; ++q) {
        acc += wt[t][q];
        if (u.y < acc && wt[t][q] > 0.0f) { k = q; break; }
    }
    while (wt[t][k] == 0.0f)
        --k;
    const size_t rr = (size_t)r[k] * AIC_T + t;
#if defined(AIC_TABLE16)
    // two levels, two random words (cl/cdf.h: the 16-bit table); u.z's word is the coarse one
    const int j = cdf16_search(coarse + rr * nblocks, tab[k], nblocks, words[2][s & 7], words[3][s & 7]);
#elif defined(AIC_SEARCH_FIXED)
    const int j = cdf_search_fixed_strided(tab[k] + t, AIC_T, nv, u.z);
#else
    const int j = cdf_search_guided_strided(tab[k] + t, AIC_T, guide + rr * gsize, gsize, nv, u.z);
#endif

    // Evaluate every technique's mixture pdf at j (a cache point's techniques side by side)
    float p[AIC_T];
    for (int q = 0; q < AIC_T; ++q)
        p[q] = 0.0f;
    for (int m = 0; m < AIC_M; ++m) {
        if (r[m] < 0)
            continue;
#ifdef AIC_TABLE16
        if (wt[0][m] > 0.0f)
            p[0] += wt[0][m] * cdf16_pdf(coarse + (size_t)r[m] * nblocks, tab[m], j);
#else
        __global const float *pv = tab[m] + (size_t)j * AIC_T;
        for (int q = 0; q < AIC_T; ++q)
            if (wt[q][m] > 0.0f)
                p[q] += wt[q][m] * cdf_step_strided(pv + q, AIC_T, j);
#endif
    }
    // p[t] > 0: j was drawn from a row where its CDF step is positive
    float factor;
#ifdef AIC_MIS_BALANCE
    float denom = 0.0f;
    for (int q = 0; q < AIC_T; ++q)
        denom += (c[q] / csum) * p[q];
    factor = denom > 0.0f ? 1.0f / denom : 0.0f;
#else
    int best = 0;
    for (int q = 1; q < AIC_T; ++q)
        if (alpha[q] * c[q] * p[q] > alpha[best] * c[best] * p[best])
            best = q;
    factor = (best == t && p[t] > 0.0f) ? 1.0f / ((c[t] / csum) * p[t]) : 0.0f;
#endif
    if (factor == 0.0f)
        continue;

    // Unoccluded contribution of the drawn VPL, over its pdf
    float g = DEPTH_CUT(vpl_term(p_i, n_i, (float3)(qx[j], qy[j], qz[j]), (float3)(mx[j], my[j], mz[j]),
                                 VPL_OMNI(j), VPL_CONE(j)), i, j);
    float e = g * factor;
    if (!(e > 0.0f))
        continue;
#ifdef AIC_GLOSSY
    // The same contribution as contrib_lum: direction-dependent W'_j and F_i (e > 0: r2 > 0);
    // a draw outside both lobes carries nothing and needs no shadow ray
    float3 dhat = vpl_dir(p_i, (float3)(qx[j], qy[j], qz[j]), (float3)(mx[j], my[j], mz[j]), VPL_OMNI(j));
    float3 wv = VPL_WEIGHT(j, dhat);
    float3 fv = RECEIVER_BRDF(i, n_i, dhat);
    if (!(wv.x * fv.x + wv.y * fv.y + wv.z * fv.z > 0.0f))
        continue;
    out_j[o] = j;
    out_e[3 * o + 0] = e * wv.x * fv.x;
    out_e[3 * o + 1] = e * wv.y * fv.y;
    out_e[3 * o + 2] = e * wv.z * fv.z;
#else
    out_j[o] = j;
    out_e[3 * o + 0] = e * wr[j] * fr[i];
    out_e[3 * o + 1] = e * wg[j] * fg[i];
    out_e[3 * o + 2] = e * wb[j] * fb[i];
#endif
    if (want_rays)
        write_ray(o, a_i, RAY_END((size_t)j, a_i), eps, 1, ray_org, ray_dir, ray_tfar);
    }
}

// Sum of a pass's visible estimates per receiver (double accumulation), and the largest
// visible estimate's luminance (the tail statistic of aic-compare):
//   out[3 * i + c] = sum_s vis[i * samples + s] * est[3 * (i * samples + s) + c]
//   peak[i] = max(0, max_s vis * Y(est)),  Y = 0.2126 R + 0.7152 G + 0.0722 B in float
__kernel void accumulate(const int np, const int samples, __global const uchar *restrict vis,
                         __global const float *restrict est, __global float *restrict out,
                         __global float *restrict peak)
{
    const int i = get_global_id(0);
    if (i >= np)
        return;
    double a = 0.0, b = 0.0, c = 0.0;
    float pk = 0.0f;
    for (int s = 0; s < samples; ++s) {
        const size_t o = (size_t)i * samples + s;
        if (vis[o]) {
            const float r = est[3 * o + 0], g = est[3 * o + 1], bl = est[3 * o + 2];
            a += r;
            b += g;
            c += bl;
            const float y = 0.2126f * r + 0.7152f * g + 0.0722f * bl;
            pk = y > pk ? y : pk;
        }
    }
    out[3 * i + 0] = (float)a;
    out[3 * i + 1] = (float)b;
    out[3 * i + 2] = (float)c;
    peak[i] = pk;
}
