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
