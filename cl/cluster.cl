// cluster.cl: one level of adaptive importance caching's 6-D clustering (section 4.1;
// launcher in aic_cl/cache/cluster.py, numpy twins cluster_points / cluster_points_thresholds).
//
// Index space: one work-item per cluster to split, s in [0, S).  Cluster s is the range
// [a, b) = [seg_a[s], seg_b[s]) of the permuted points: keys[d * n + i] is coordinate d of
// point i (D rows of n doubles), member[i] its index into the caller's points.
//   lo_d, hi_d = min, max over the range of coordinate d   (the cluster's tight box)
//   axis = the first d with the largest hi_d - lo_d       (numpy's argmax)
//   left = key[axis] <= (lo_axis + hi_axis) / 2             (the box's midpoint, in double)
// A box at most min_extent on every axis, or a single point, is not split: nleft[s] = -1.
// Otherwise the range is partitioned stably, the left points first, and nleft[s] is their
// count (both halves are non-empty: the midpoint of a real extent separates lo from hi).
// Ranges of one launch are disjoint; tmp (D rows of n doubles) and tmp_member hold the
// right points of each range at the same positions while it is partitioned.  The kernel
// reads and writes keys through several pointers (row, key): no restrict on them.
// D = 6: a point is its normalised position and its normal
#define AIC_D 6

// Left values of row[a, b) compacted in place (the write never overtakes the read), right
// values through spare[a, ..) to just after them; key[i] <= mid says left.  Both writes
// happen and only one index moves: no branch for the CPU to mispredict on unsorted points.
void partition_row(__global double *row, __global double *spare, __global const double *key, const double mid,
                   const int a, const int b, const int nl)
{
    int l = a, r = a;
    for (int i = a; i < b; ++i) {
        const double v = row[i];
        const int left = key[i] <= mid;
        row[l] = v;
        spare[r] = v;
        l += left;
        r += 1 - left;
    }
    for (int i = a; i < r; ++i)
        row[nl + i] = spare[i];
}

void partition_member(__global int *member, __global int *spare, __global const double *key, const double mid,
                      const int a, const int b, const int nl)
{
    int l = a, r = a;
    for (int i = a; i < b; ++i) {
        const int m = member[i];
        const int left = key[i] <= mid;
        member[l] = m;
        spare[r] = m;
        l += left;
        r += 1 - left;
    }
    for (int i = a; i < r; ++i)
        member[nl + i] = spare[i];
}

__kernel void cluster_split(const int S, const int n, __global const int *restrict seg_a,
                            __global const int *restrict seg_b, __global double *keys,
                            __global int *member, __global double *tmp,
                            __global int *tmp_member, const double min_extent,
                            __global int *restrict nleft)
{
    const int s = get_global_id(0);
    if (s >= S)
        return;
    const int a = seg_a[s], b = seg_b[s];
    // Compute the cluster's tight box
    double lo[AIC_D], hi[AIC_D];
    for (int d = 0; d < AIC_D; ++d) {
        __global const double *row = keys + (size_t)d * n;
        double l = row[a], h = row[a];
        for (int i = a + 1; i < b; ++i) {
            const double v = row[i];
            l = v < l ? v : l;
            h = v > h ? v : h;
        }
        lo[d] = l;
        hi[d] = h;
    }
    // Choose the longest axis, the first of equal ones
    int axis = 0;
    double ext = hi[0] - lo[0];
    for (int d = 1; d < AIC_D; ++d) {
        const double e = hi[d] - lo[d];
        if (e > ext) {
            ext = e;
            axis = d;
        }
    }
    if (!(ext > min_extent) || b - a < 2) {
        nleft[s] = -1;
        return;
    }
    const double mid = (lo[axis] + hi[axis]) / 2;
    // Count the left points
    __global const double *key = keys + (size_t)axis * n;
    int nl = 0;
    for (int i = a; i < b; ++i)
        nl += key[i] <= mid;
    // Partition stably, a row at a time; the split axis's row last, since it decides every move
    for (int d = 0; d < AIC_D; ++d)
        if (d != axis)
            partition_row(keys + (size_t)d * n, tmp + (size_t)d * n, key, mid, a, b, nl);
    partition_member(member, tmp_member, key, mid, a, b, nl);
    partition_row(keys + (size_t)axis * n, tmp + (size_t)axis * n, key, mid, a, b, nl);
    nleft[s] = nl;
}
