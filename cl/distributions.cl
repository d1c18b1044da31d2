// distributions.cl: per-cache-point distributions after cache generation (launcher: aic_cl/cache/distributions.py).
//
// Index space of alpha_max_premultiply (2-D):
//   dim 0: j in [0, nv)   VPL
//   dim 1: r in [0, R)    cache point; its T techniques are rows r * T + t of w and out
// For each (r, j) the technique t* = argmax_t alpha_t w[r, t, j] / mass[r, t] (lowest t on
// ties, rows of zero mass excluded) keeps its weight; every other technique's weight at j
// becomes 0.  So each cache point's techniques partition the VPLs, and no technique spends
// samples where the alpha-max heuristic would give them weight 0 at the cache point.
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#define AIC_TMAX 8  // aic_cl.cache.distributions: at most this many techniques

// The technique that keeps w[r, ., j]: argmax_t alpha_t w[r, t, j] inv_mass[r, t], lowest t on
// ties, -1 when every product is 0 (alpha_max_premultiply's choice)
inline int alpha_max_winner(const int T, const int nv, const int r, const int j, __global const float *restrict w,
                            __global const float *restrict inv_mass, __constant float *alpha)
{
    int best = -1;
    float best_v = 0.0f;
    for (int t = 0; t < T; ++t) {
        float v = alpha[t] * w[((size_t)r * T + t) * nv + j] * inv_mass[r * T + t];
        if (v > best_v) {
            best_v = v;
            best = t;
        }
    }
    return best;
}

__kernel void alpha_max_premultiply(const int R, const int T, const int nv,
                                    __global const float *restrict w,
                                    __global const float *restrict inv_mass,
                                    __constant float *alpha,
                                    __global float *restrict out)
{
    const int j = get_global_id(0);
    const int r = get_global_id(1);
    if (j >= nv || r >= R)
        return;
    const int best = alpha_max_winner(T, nv, r, j, w, inv_mass, alpha);
    for (int t = 0; t < T; ++t) {
        size_t o = ((size_t)r * T + t) * nv + j;
        out[o] = (t == best) ? w[o] : 0.0f;
    }
}

// Cache points rs .. rs + R - 1 of a tile's row-major CDFs into a bank of an interleaved table
// (aic_cl/cdf_table.py: CdfTable), from cache point r_out of the bank on:
//   out[(r_out + r) * nv + j) * T + t] = cdf[((rs + r) * T + t) * nv + j]
// Index space (2-D): dim 0 j in [0, nv), dim 1 r in [0, R).
__kernel void interleave_into(const int R, const int T, const int nv, const int rs, __global const float *restrict cdf,
                              __global float *restrict out, const ulong r_out)
{
    const int j = get_global_id(0);
    const int r = get_global_id(1);
    if (j >= nv || r >= R)
        return;
    for (int t = 0; t < T; ++t)
        out[((r_out + r) * nv + j) * T + t] = cdf[((size_t)(rs + r) * T + t) * nv + j];
}

// The mixture sampler's table (aic_cl/cache/distributions.py: alpha_max_mixture): each cache
// point's techniques, alpha-max partitioned as in alpha_max_premultiply, summed with their
// fractions into one row,
//   mix[r, j] = c_t* w[r, t*, j] / mass'[r, t*]     (0 where no technique wins j)
// where mass'[r, t] is the sum of the weights technique t keeps at cache point r after the
// partition.  Two launches: the partitioned masses in chunks, then the rows; the host sums the
// chunks in order and passes scale[r, t] = c_t / mass'[r, t] (0 for a zero mass).  The CDF
// build then normalises each row by its sum, so the fractions are those of the techniques
// that keep some weight at r, renormalised.
//
// Index space of alpha_max_masses (2-D): dim 0 chunk c in [0, nc), dim 1 r in [0, R); chunk c holds the VPLs
// [c * chunk, (c + 1) * chunk) of cache point r:
//   part[(r * nc + c) * T + t] = sum of w[r, t, j] over the chunk's j that t keeps (double, in j order)
__kernel void alpha_max_masses(const int R, const int T, const int nv, const int chunk, const int nc,
                               __global const float *restrict w, __global const float *restrict inv_mass,
                               __constant float *alpha, __global double *restrict part)
{
    const int c = get_global_id(0);
    const int r = get_global_id(1);
    if (c >= nc || r >= R)
        return;
    double s[AIC_TMAX];
    for (int t = 0; t < AIC_TMAX; ++t)
        s[t] = 0.0;
    const int hi = min((c + 1) * chunk, nv);
    for (int j = c * chunk; j < hi; ++j) {
        const int best = alpha_max_winner(T, nv, r, j, w, inv_mass, alpha);
        if (best >= 0)
            s[best] += (double)w[((size_t)r * T + best) * nv + j];
    }
    for (int t = 0; t < T; ++t)
        part[((size_t)r * nc + c) * T + t] = s[t];
}

// Index space of alpha_max_mixture (2-D): dim 0 j in [0, nv), dim 1 r in [0, R):
//   mix[r * nv + j] = w[r, t*, j] * scale[r * T + t*]   (0 when no technique wins j)
__kernel void alpha_max_mixture(const int R, const int T, const int nv, __global const float *restrict w,
                                __global const float *restrict inv_mass, __constant float *alpha,
                                __global const float *restrict scale, __global float *restrict mix)
{
    const int j = get_global_id(0);
    const int r = get_global_id(1);
    if (j >= nv || r >= R)
        return;
    const int best = alpha_max_winner(T, nv, r, j, w, inv_mass, alpha);
    mix[(size_t)r * nv + j] = best >= 0 ? w[((size_t)r * T + best) * nv + j] * scale[r * T + best] : 0.0f;
}
