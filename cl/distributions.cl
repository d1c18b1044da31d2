// distributions.cl: per-cache-point distributions after cache generation (launcher: aic_cl/cache/distributions.py).
//
// Index space of alpha_max_premultiply (2-D):
//   dim 0: j in [0, nv)   VPL
//   dim 1: r in [0, R)    cache point; its T techniques are rows r * T + t of w and out
// For each (r, j) the technique t* = argmax_t alpha_t w[r, t, j] / mass[r, t] (lowest t on
// ties, rows of zero mass excluded) keeps its weight; every other technique's weight at j
// becomes 0.  So each cache point's techniques partition the VPLs, and no technique spends
// samples where the alpha-max heuristic would give them weight 0 at the cache point.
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
    int best = -1;
    float best_v = 0.0f;
    for (int t = 0; t < T; ++t) {
        // inv_mass is 0 for zero-mass rows (no division here): they never win
        float v = alpha[t] * w[((size_t)r * T + t) * nv + j] * inv_mass[r * T + t];
        if (v > best_v) {
            best_v = v;
            best = t;
        }
    }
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
