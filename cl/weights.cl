// weights.cl: Clarberg-Akenine-Moller interpolation weights of a receiver's M cache points
// (adaptive importance caching, eqs. 2-4; launcher and twin in aic_cl/cache/weights.py).
//
// Index space: one work-item per receiver i; its cache points rec[i * M + k] (-1: none).
//   v = (c_k - x) / |c_k - x|,  d = |c_k - x|,  theta = angle(n_x, n_k)
//   w(d, theta) = (1 - theta / pi) (1 - d' / (1 + lambda d')),   d' = d / d_max
//   w_hat = (w - w(d_max, theta_max)) / (1 - w(d_max, theta_max))
//   w_k = sqrt(1 - |n_x . v|) * max(w_hat, 0), and 0 beyond the search range d > d_max
//   (eq. 4 alone never reaches zero with distance: 1 - d'/(1 + lambda d') > 1 - 1/lambda)
// Degenerate cases, on purpose:
//   d = 0 (the cache point is the receiver itself): v is undefined; the cache point is as close as a
//     cache point can be, so the direction factor is 1.
//   every weight 0 (no cache point within d_max and theta_max): equal weights over the found
//     cache points, importance caching's interpolation, so the receiver still gets an estimate.
// Weights are normalised to sum to 1 over the receiver's cache points.
#include "fmath.h"

#ifndef AIC_M
#define AIC_M 3
#endif

__kernel void clarberg_weights(const int n, __global const int *restrict rec,
                               __global const float *restrict px, __global const float *restrict py,
                               __global const float *restrict pz, __global const float *restrict nx,
                               __global const float *restrict ny, __global const float *restrict nz,
                               __global const float *restrict cx, __global const float *restrict cy,
                               __global const float *restrict cz, __global const float *restrict cnx,
                               __global const float *restrict cny, __global const float *restrict cnz,
                               const float inv_dmax, const float lambda, const float w_floor,
                               __global float *restrict out)
{
    const int i = get_global_id(0);
    if (i >= n)
        return;
    const float3 x = (float3)(px[i], py[i], pz[i]);
    const float3 nrm = (float3)(nx[i], ny[i], nz[i]);
    float w[AIC_M];
    float sum = 0.0f;
    int found = 0;
    for (int k = 0; k < AIC_M; ++k) {
        const int r = rec[i * AIC_M + k];
        w[k] = 0.0f;
        if (r < 0)
            continue;
        ++found;
        const float3 dv = (float3)(cx[r], cy[r], cz[r]) - x;
        const float d = length(dv);
        // atan2 of |n x n_k| and n . n_k: acos loses half the digits for nearly parallel normals
        const float3 nk = (float3)(cnx[r], cny[r], cnz[r]);
        const float theta = atan2(length(cross(nrm, nk)), dot(nrm, nk));
        // inv_dmax = 1 / d_max with d_max > 0 (settings check); 1 + lambda dp >= 1 below
        const float dp = d * inv_dmax;
        const float wdt = (1.0f - theta * M_1_PI_F) * (1.0f - dp / (1.0f + lambda * dp));
        // 1 - w_floor > 0: w_floor = w(d_max, theta_max) < 1 for theta_max > 0 (checked on the host)
        const float what = (wdt - w_floor) / (1.0f - w_floor);
        // d > 0 makes dv / d well defined; d = 0 takes direction factor 1.  1 - |cos| is
        // formed as sin^2 / (1 + |cos|): no cancellation when v is almost along n
        float dir = 1.0f;
        if (d > 0.0f) {
            const float3 v = dv / d;
            const float3 s = cross(nrm, v);
            dir = sqrt(dot(s, s) / (1.0f + fabs(dot(nrm, v))));
        }
        w[k] = (what > 0.0f && dp <= 1.0f) ? dir * what : 0.0f;
        sum += w[k];
    }
    for (int k = 0; k < AIC_M; ++k) {
        const int r = rec[i * AIC_M + k];
        float v;
        if (sum > 0.0f)
            v = w[k] / sum;
        else  // every weight zero: equal weights over the found cache points (found > 0 when r >= 0)
            v = r >= 0 ? 1.0f / (float)found : 0.0f;
        out[i * AIC_M + k] = v;
    }
}

// Insertion criterion: L1 distance between a cache point's distribution and the one
// interpolated from its neighbours, over the contribution matrix rows.
//   out[r] = sum_j | pdf[r, j] - sum_k nw[r, k] pdf[nb[r, k], j] |      (in [0, 2])
// One work-item per cache point; double accumulation over the nv entries.
__kernel void interpolation_l1(const int R, const int nv, __global const float *restrict pdf,
                               __global const int *restrict nb, __global const float *restrict nw,
                               __global float *restrict out)
{
    const int r = get_global_id(0);
    if (r >= R)
        return;
    __global const float *own = pdf + (size_t)r * nv;
    int idx[AIC_M];
    float wk[AIC_M];
    for (int k = 0; k < AIC_M; ++k) {
        idx[k] = nb[r * AIC_M + k];
        wk[k] = idx[k] >= 0 ? nw[r * AIC_M + k] : 0.0f;
    }
    double acc = 0.0;
    for (int j = 0; j < nv; ++j) {
        float interp = 0.0f;
        for (int k = 0; k < AIC_M; ++k)
            if (wk[k] > 0.0f)
                interp += wk[k] * pdf[(size_t)idx[k] * nv + j];
        acc += aic_fabs(own[j] - interp);
    }
    out[r] = (float)acc;
}
