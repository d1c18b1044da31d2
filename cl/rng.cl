// rng.cl: the random-number header as a kernel, for tests against the numpy twin.
//   out[4 * i + k] = word k of Philox4x32-10 at key (seed, salt), counter (pixel[i], sample[i], stream, 0)
#include "rng.h"

__kernel void rng_fill(const uint seed, const uint stream, const int n,
                       __global const uint *restrict pixel, __global const uint *restrict sample,
                       __global uint *restrict out)
{
    const int i = get_global_id(0);
    if (i >= n)
        return;
    uint4 w = rng_words(seed, pixel[i], sample[i], stream);
    vstore4(w, i, out);
}

// The 8-lane form: out[4 * (8 * g + l) + k] = word k of counter (pixel[g], sample[g] + l, stream, 0)
__kernel void rng_fill8(const uint seed, const uint stream, const int n,
                        __global const uint *restrict pixel, __global const uint *restrict sample,
                        __global uint *restrict out)
{
    const int g = get_global_id(0);
    if (g >= n)
        return;
    uint w[4][8];
    rng_words8(seed, pixel[g], sample[g], stream, w);
    for (int l = 0; l < 8; ++l)
        for (int k = 0; k < 4; ++k)
            out[4 * (8 * (size_t)g + l) + k] = w[k][l];
}
