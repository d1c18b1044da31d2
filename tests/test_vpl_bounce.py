"""One bounce through an opening: the VPL estimate against a path-traced gather.

A room lit only through a small window in its ceiling, as Sponza's atrium is by its sun:
an area light high above the window (most of its light paths miss the room) and a sun
(paths from the disc of the bounding sphere).  The floor patch under the window is the
only source of the walls' one-bounce light.  The expected one-bounce VPL estimate (bounce
VPLs of many light paths, exact visibility, no clamp) must equal a gather computed with
the same geometry and materials: cosine-distributed rays from each shading point, next
event estimation towards both lights at the surfaces they hit.  Offsets, disc radius,
light powers, one-sided materials or oriented normals that were wrong at the VPLs would
show as a bias here; undersampling alone shows only as noise.
"""

import numpy as np

from aic_cl.contrib import contrib_rgb_np
from aic_cl.embree import Tracer
from aic_cl.points import Clamp
from aic_cl.scene import DirectionalLight, Material
from aic_cl.surface import SurfaceCache, shading_points, surface_at
from aic_cl.vpl import _cosine_hemisphere, trace_vpls

from _scenes import make_scene, quad, window_room

SUN = DirectionalLight((0.25, 0.15, -1.0), (2.0, 2.0, 2.0))
LIGHT_Z, LIGHT_HALF, LIGHT_LE = 3.0, 0.4, 6.0


def _room(res=16):
    """:func:`window_room` with an area light above the window facing down, and a sun."""
    base = window_room(res=res, max_depth=3, sun=SUN)
    tris = np.concatenate([base.positions[base.triangles].astype(np.float64),
                           quad((0.1, 0.0, LIGHT_Z), (0, LIGHT_HALF, 0), (LIGHT_HALF, 0, 0))])  # front side -z
    mats = list(base.materials) + [Material("light", reflectance=np.zeros(3))]
    tm = np.concatenate([base.tri_material, [len(mats) - 1] * 2])
    em = np.zeros((len(tris), 3))
    em[-2:] = LIGHT_LE
    return make_scene(tris, mats, tm, tri_emission=em, camera=base.camera, max_depth=3,
                      name="window-room-lamp").replace(directional_lights=(SUN,))


def _one_bounce_vpl(scene, tracer, cache, rec, count, seed):
    """(n, 3): the sum over the bounce VPLs of ``count`` VPLs of W G f V at the receivers."""
    v = trace_vpls(scene, tracer, count, seed=seed, cache=cache)
    b = v.take(np.flatnonzero(v.depth == 1))
    c = contrib_rgb_np(rec, b, Clamp("none"))
    ii, jj = np.nonzero(c.any(axis=2))
    vis = np.zeros(c.shape[:2])
    vis[ii, jj] = tracer.visible(rec.ray_origin[ii], b.ray_target[jj])
    return np.einsum("ijc,ij->ic", c, vis)


def _gather(scene, tracer, cache, rec, k, rng):
    """(k, n, 3): k one-bounce estimates per receiver by cosine gathering + one light sample each
    towards the area light (uniform on its area) and the sun."""
    em = np.flatnonzero(scene.emissive_mask)
    area = cache.area[em].sum()
    n = len(rec)
    out = np.zeros((k, n, 3))
    for s in range(k):
        d = _cosine_hemisphere(rng, rec.normal.astype(np.float64))
        h = tracer.intersect(rec.ray_origin, d)
        idx = np.flatnonzero(h.hit)
        sh = surface_at(cache, h.prim[idx], h.u[idx], h.v[idx], d[idx])
        m = len(idx)
        t = em[rng.integers(0, len(em), m)]
        r1, r2 = np.sqrt(rng.random(m)), rng.random(m)
        q = cache.p0[t] + ((1 - r2) * r1)[:, None] * cache.e1[t] + (r2 * r1)[:, None] * cache.e2[t]
        wl = q - sh.position
        dist = np.linalg.norm(wl, axis=1)
        wl /= dist[:, None]
        cx = np.einsum("ij,ij->i", wl, sh.ns)
        cl = -np.einsum("ij,ij->i", wl, cache.ng[t])
        vis = tracer.visible(sh.position + tracer.eps * sh.ng, q + tracer.eps * cache.ng[t])
        e_area = np.where(((cx > 0) & (cl > 0) & vis)[:, None],
                          scene.tri_emission[t] * (cx * cl / dist ** 2 * area)[:, None], 0.0)
        ws = -SUN.direction
        cs = sh.ns @ ws
        free = ~tracer.occluded(sh.position + tracer.eps * sh.ng, np.broadcast_to(ws, (m, 3)),
                                np.full(m, 1e3, np.float32))
        e_sun = np.where(((cs > 0) & free)[:, None], SUN.irradiance * cs[:, None], 0.0)
        out[s, idx] = sh.albedo / np.pi * (e_area + e_sun)
    return out * (rec.brdf.astype(np.float64) * np.pi)[None]


def test_one_bounce_through_an_opening_matches_a_gather():
    scene = _room()
    tracer = Tracer(scene.positions, scene.triangles, threads=2)
    try:
        cache = SurfaceCache(scene)
        rec, _ = shading_points(scene, tracer, cache)
        sets = np.stack([_one_bounce_vpl(scene, tracer, cache, rec, 40000, seed) for seed in range(6)])
        g = _gather(scene, tracer, cache, rec, 3000, np.random.default_rng(3))
    finally:
        tracer.close()
    # per 4 x 4 pixel block (every receiver here is a pixel), channel 1: z of the difference
    res = scene.camera.width
    full = np.zeros((2, res * res))
    se2 = np.zeros((2, res * res))
    full[0, rec.pixel], se2[0, rec.pixel] = sets[..., 1].mean(0), sets[..., 1].var(0, ddof=1) / len(sets)
    full[1, rec.pixel], se2[1, rec.pixel] = g[..., 1].mean(0), g[..., 1].var(0, ddof=1) / len(g)

    def blocks(x):
        return x.reshape(-1, res // 4, 4, res // 4, 4).sum(axis=(2, 4)) / 16

    b, bse = blocks(full), np.sqrt(blocks(se2) / 16)
    lit = b[1] > 0.05 * b[1].max()
    assert lit.sum() >= 8
    z = (b[0] - b[1])[lit] / np.hypot(bse[0], bse[1])[lit]
    assert np.abs(z).max() < 4.5, (np.abs(z).max(), b[0][lit] / b[1][lit])
    # and the whole image within 3 %
    ratio = full[0].sum() / full[1].sum()
    assert abs(ratio - 1) < 0.03, ratio
