"""Anisotropic roughconductors (aic_cl/bsdf.py, cl/bsdf.h, feature ``anisotropic``): the lobe
against Mitsuba 3's own eval in a known frame, the shading frame's tangent against
Mitsuba's mesh intersection, the kernels against the twins at awkward sizes, the bound,
the light tracer's sampler (chi-square against its pdf, mean weight = directional albedo),
and scenes without an anisotropic lobe left as they were."""

import numpy as np
import pyopencl as cl
import pytest
from pyopencl.tools import pytest_generate_tests_for_pyopencl
from scipy import stats

from aic_cl import bsdf, contrib
from aic_cl.points import Clamp, Lobes, Receivers, VPLs
from aic_cl.scene import Material
from aic_cl.scene.mitsuba.bsdfs import CONDUCTOR_PRESETS
from aic_cl.surface import shading_tangents, triangle_dp_du

from _scenes import region_points
from _twins import assert_kernels_match_twins

pytest_generate_tests = pytest_generate_tests_for_pyopencl  # the ctx_factory fixture

CU = CONDUCTOR_PRESETS["Cu"]
AU = CONDUCTOR_PRESETS["Au"]


def _unit(a):
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def _aniso(name, dist, au, av, preset=CU):
    return Material(name, np.zeros(3), kind="roughconductor", specular=(0.9, 1.0, 0.8), alpha=au, alpha_v=av,
                    distribution=dist, cond_eta=preset[0], cond_k=preset[1])


#: anisotropic rows of both distributions, extremes included, then isotropic and diffuse ones
MATERIALS = [_aniso("ggx", "ggx", 0.05, 0.5), _aniso("beck", "beckmann", 0.4, 0.1, AU),
             _aniso("ggx_thin", "ggx", 1e-3, 0.8), _aniso("beck_thin", "beckmann", 0.9, 2e-3),
             Material("iso", np.zeros(3), kind="roughconductor", specular=np.ones(3), alpha=0.3, distribution="ggx",
                      cond_eta=CU[0], cond_k=CU[1]),
             Material("rp", (0.8, 0.3, 0.1), kind="roughplastic", specular=np.ones(3), alpha=0.2, distribution="ggx"),
             Material("d", np.full(3, 0.6))]


def _frames(rng, k):
    """k random orthonormal frames: normals and tangents (k, 3)."""
    n = _unit(rng.standard_normal((k, 3)))
    s = _unit(np.cross(n, rng.standard_normal((k, 3))))
    return n, s


def _to_world(loc, n, s):
    return loc[:, :1] * s + loc[:, 1:2] * np.cross(n, s) + loc[:, 2:3] * n


@pytest.mark.parametrize("dist, au, av", [("ggx", 0.05, 0.5), ("beckmann", 0.4, 0.1), ("ggx", 0.7, 0.02),
                                          ("beckmann", 0.03, 0.6)])
def test_eval_matches_mitsuba(dist, au, av):
    """f cos of an anisotropic roughconductor (GGX and Beckmann, either axis the rough one)
    at 300 random direction pairs in random world frames (normal n, tangent s) against
    ``bsdf.eval`` of Mitsuba 3's plugin (scalar_rgb) with ``sh_frame = (s, n x s, n)``:
    closed forms, so float rounding (1e-4 per pair, 1e-5 on the sum)."""
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("scalar_rgb")
    m = _aniso("m", dist, au, av)
    table, idx = bsdf.material_table([m])
    rng = np.random.default_rng(7)
    k = 300
    n, s = _frames(rng, k)
    wl, vl = _unit(rng.standard_normal((k, 3))), _unit(rng.standard_normal((k, 3)))
    wl[:, 2], vl[:, 2] = np.abs(wl[:, 2]), np.abs(vl[:, 2])
    got = bsdf.bsdf_eval(table, np.full(k, idx[0]), n, _to_world(wl, n, s), _to_world(vl, n, s), np.zeros((k, 3)),
                         np.tile(m.specular, (k, 1)), tangent=s) * vl[:, 2:3]
    plugin = mi.load_dict({"type": "roughconductor", "distribution": dist, "alpha_u": au, "alpha_v": av,
                           "eta": {"type": "rgb", "value": list(CU[0])}, "k": {"type": "rgb", "value": list(CU[1])},
                           "specular_reflectance": {"type": "rgb", "value": m.specular.tolist()}})
    ref = []
    for a, b, nn, ss in zip(wl, vl, n, s):
        si = mi.SurfaceInteraction3f()
        si.sh_frame = mi.Frame3f(mi.Vector3f(*ss), mi.Vector3f(*np.cross(nn, ss)), mi.Vector3f(*nn))
        si.wi = mi.Vector3f(*a)
        v = plugin.eval(mi.BSDFContext(), si, mi.Vector3f(*b))
        ref.append([v[0], v[1], v[2]])
    ref = np.array(ref)
    assert (ref > 0).mean() > 0.2
    rel = np.abs(got - ref) / np.maximum(np.abs(ref), 1e-3 * np.abs(ref).max())
    assert rel.max() < 1e-4, rel.max()
    assert abs(got.sum() / ref.sum() - 1) < 1e-5
    # the isotropic simulation of the same material is far off (what the test would catch)
    iso = Material("i", np.zeros(3), kind="roughconductor", specular=m.specular, alpha=np.sqrt(au * av),
                   distribution=dist, cond_eta=CU[0], cond_k=CU[1])
    ti, ii = bsdf.material_table([iso])
    got_iso = bsdf.bsdf_eval(ti, np.full(k, ii[0]), n, _to_world(wl, n, s), _to_world(vl, n, s), np.zeros((k, 3)),
                             np.tile(m.specular, (k, 1))) * vl[:, 2:3]
    assert (np.abs(got_iso - ref) / np.maximum(np.abs(ref), 1e-3 * np.abs(ref).max())).max() > 0.5


def test_tangents_are_mitsubas_shading_frame():
    """The tangent aic_cl gives a hit (:func:`triangle_dp_du`, :func:`shading_tangents`) is
    the ``sh_frame.s`` of Mitsuba 3's mesh intersection (up to sign, which no lobe sees), on a
    mesh with random uvs and vertex normals, with some triangles' uvs degenerate (the face
    normal's ``coordinate_system``), and on the same mesh without uvs (dp/du along the first
    edge)."""
    mi = pytest.importorskip("mitsuba")
    import drjit as dr
    mi.set_variant("scalar_rgb")
    rng = np.random.default_rng(3)
    # a bumpy height field of 6 x 6 quads
    g = np.linspace(-1, 1, 7)
    X, Y = np.meshgrid(g, g, indexing="ij")
    pos = np.stack([X.ravel(), Y.ravel(), 0.15 * rng.standard_normal(X.size)], axis=1)
    idx = np.arange(X.size).reshape(7, 7)
    tri = np.concatenate([np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:]], -1).reshape(-1, 3),
                          np.stack([idx[:-1, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 3)])
    nrm = _unit(np.array([0, 0, 1.0]) + 0.3 * rng.standard_normal((X.size, 3)))
    uv = rng.random((X.size, 2))
    uv[idx[:2, :2].ravel()] = 0.5  # the triangles at one corner: a degenerate uv triangle
    for with_uv in (True, False):
        mesh = mi.Mesh("m", X.size, len(tri), has_vertex_normals=True, has_vertex_texcoords=with_uv)
        p = mi.traverse(mesh)
        p["vertex_positions"] = dr.scalar.ArrayXf(pos.astype(np.float32).ravel())
        p["vertex_normals"] = dr.scalar.ArrayXf(nrm.astype(np.float32).ravel())
        p["faces"] = dr.scalar.ArrayXu(tri.astype(np.uint32).ravel())
        if with_uv:
            p["vertex_texcoords"] = dr.scalar.ArrayXf(uv.astype(np.float32).ravel())
        p.update()
        scene = mi.load_dict({"type": "scene", "m": mesh})
        ours = type("S", (), {})()
        ours.triangles = tri
        ours.uvs = (uv if with_uv else np.zeros_like(uv)).astype(np.float32)
        p32 = pos.astype(np.float32).astype(np.float64)
        e1, e2 = p32[tri[:, 1]] - p32[tri[:, 0]], p32[tri[:, 2]] - p32[tri[:, 0]]
        ng = _unit(np.cross(e1, e2))
        dpdu = triangle_dp_du(ours, e1, e2, ng)
        got, ref, degenerate = [], [], 0
        for x, y in rng.uniform(-0.95, 0.95, (300, 2)):
            ray = mi.Ray3f(mi.Point3f(x, y, 2.0), mi.Vector3f(0, 0, -1))
            pi = scene.ray_intersect_preliminary(ray)
            assert pi.is_valid()
            si = pi.compute_surface_interaction(ray)
            f, b1, b2 = int(pi.prim_index), float(pi.prim_uv[0]), float(pi.prim_uv[1])
            degenerate += bool(with_uv and np.all(uv[tri[f]] == 0.5))
            n32 = nrm.astype(np.float32).astype(np.float64)[tri[f]]
            ns = _unit((1 - b1 - b2) * n32[0] + b1 * n32[1] + b2 * n32[2])
            got.append(shading_tangents(dpdu[f:f + 1], ns[None])[0])
            ref.append([si.sh_frame.s[0], si.sh_frame.s[1], si.sh_frame.s[2]])
        assert not with_uv or degenerate > 0  # some rays hit the degenerate corner
        dots = np.abs(np.einsum("ij,ij->i", np.array(got), np.array(ref)))
        assert dots.min() > 1 - 1e-4, (with_uv, dots.min())


def _sets(n, m, seed):
    """Receivers and VPLs of every material of MATERIALS with random frames and directions."""
    rng = np.random.default_rng(seed)
    table, index = bsdf.material_table(MATERIALS)

    def lobes(k, scale, nrm):
        mi = rng.integers(0, len(MATERIALS), k)
        spec = np.stack([MATERIALS[i].specular for i in mi]) * scale * rng.random((k, 1))
        tan = _unit(np.cross(nrm, rng.standard_normal((k, 3))))
        return Lobes(_unit(rng.standard_normal((k, 3))), spec, index[mi], table, tan)

    pn = _unit(rng.standard_normal((n, 3)))
    pts = Receivers(rng.random((n, 3)), pn, rng.random((n, 3)), rng.random((n, 3)) / np.pi, np.arange(n),
                    glossy=lobes(n, 1.0, pn))
    vn = _unit(rng.standard_normal((m, 3)))
    vpls = VPLs(rng.random((m, 3)), vn, rng.random((m, 3)), rng.random((m, 3)) * 10 ** rng.uniform(-3, 3, (m, 1)),
                np.zeros(m, bool), np.ones(m), glossy=lobes(m, 10.0, vn))
    return pts, vpls


@pytest.mark.parametrize("n, m", [(1, 1), (7, 257), (257, 1019), (13, 4099)])
@pytest.mark.parametrize("clamp", [Clamp("rmin", 0.05), Clamp("none")], ids=lambda c: c.mode)
def test_kernels_match_twins(ctx_factory, n, m, clamp):
    """contrib_lum, contrib_visible_sum and contrib_bound_lum of anisotropic receivers and
    VPLs beside isotropic and diffuse ones: float32 against the float64 twins, 1e-4 relative
    in at least 99.9 % of the pairs (float32 near the lobes' cut-offs and in alpha 1e-3
    lobes), every value finite and non-negative; the bound holds at the point itself."""
    queue = cl.CommandQueue(ctx_factory())
    pts, vpls = _sets(n, m, seed=n * 31 + m)
    lum_np, b_np = assert_kernels_match_twins(queue, pts, vpls, clamp, np.zeros(n), flags=("-DAIC_ANISOTROPIC",))
    assert np.all(lum_np <= b_np * (1 + 1e-9) + 1e-30)


def test_builds_refuse_anisotropic_lobes_without_the_feature(ctx_factory):
    """An anisotropic table needs the ``anisotropic`` build (VPLs on upload, receivers at
    launch) and points that carry tangents, rather than evaluating the lobe isotropically."""
    queue = cl.CommandQueue(ctx_factory())
    pts, vpls = _sets(3, 5, seed=1)
    with pytest.raises(ValueError, match="anisotropic"):
        contrib.DeviceVPLs(queue, vpls, Clamp("none"), {"glossy": True, "microfacet": True})
    g = vpls.glossy
    plain = VPLs(vpls.position, vpls.normal, vpls.ray_target, vpls.weight, vpls.omni, vpls.depth)
    dv = contrib.DeviceVPLs(queue, plain, Clamp("none"), {"glossy": True, "microfacet": True})
    with pytest.raises(ValueError, match="anisotropic"):
        contrib.contrib_lum(queue, pts, dv)
    no_tangent = VPLs(vpls.position, vpls.normal, vpls.ray_target, vpls.weight, vpls.omni, vpls.depth,
                      glossy=Lobes(g.w, g.spec, np.full(len(g), 0, np.int32), g.table))
    with pytest.raises(ValueError, match="tangents"):
        contrib.DeviceVPLs(queue, no_tangent, Clamp("none"))


@pytest.mark.parametrize("dist", ["ggx", "beckmann"])
def test_bound_holds_for_every_pair(dist):
    """:func:`aic_cl.bsdf.lobe_max_aniso` exceeds D G1 G1 / (4 cos_w cos_v) at 200,000 pairs
    per roughness pair (half of them near the peak: v the mirror of w about a normal drawn
    from D), for roughness ratios up to 900, and equals the isotropic bound at au = av."""
    rng = np.random.default_rng(2)
    beck = dist == "beckmann"
    for au, av in [(0.05, 0.5), (1e-3, 0.9), (0.9, 1e-3), (0.3, 0.3), (1.2, 0.4)]:
        m = Material("m", np.zeros(3), kind="roughconductor", specular=np.ones(3), alpha=au, alpha_v=av,
                     distribution=dist, cond_eta=np.ones(3), cond_k=np.zeros(3))
        table, idx = bsdf.material_table([m])
        table[:, bsdf.FRESNEL] = bsdf.FRESNEL_ONE  # F = 1: the bound is of the rest
        k = 100_000
        n = np.tile([0, 0, 1.0], (2 * k, 1))
        s = np.tile([1.0, 0, 0], (2 * k, 1))
        w = _unit(rng.standard_normal((2 * k, 3)))
        w[:, 2] = np.abs(w[:, 2])
        v = _unit(rng.standard_normal((2 * k, 3)))
        v[:, 2] = np.abs(v[:, 2])
        h = bsdf._sample_normals_aniso(table, np.full(k, idx[0]), n[:k], s[:k], rng.random(k), rng.random(k), n[:k])
        v[k:] = 2 * np.einsum("ij,ij->i", w[k:], h)[:, None] * h - w[k:]
        lobe = bsdf.lobe_eval(table.astype(np.float64), np.full(2 * k, idx[0]), n, w, v, tangent=s)[:, 0]
        assert np.all(lobe <= table[0, bsdf.FMAX] * (1 + 1e-6)), (au, av, lobe.max(), table[0, bsdf.FMAX])
        assert lobe.max() > 0
    assert bsdf.lobe_max_aniso(0.3, 0.3, beck) == pytest.approx(bsdf._lobe_max(0.3, beck), rel=1e-12)


def test_bound_holds_over_the_region():
    """Anisotropic receivers of a cache point's region (normals in the cone, any tangent and
    view direction) and anisotropic VPLs: no contribution exceeds the bound."""
    rng = np.random.default_rng(5)
    clamp = Clamp("rmin", 0.02)
    table, index = bsdf.material_table(MATERIALS)
    _, vpls = _sets(1, 3000, seed=9)
    vpls = VPLs(vpls.position * 4 - 2, vpls.normal, vpls.ray_target, vpls.weight, vpls.omni, vpls.depth,
                glossy=vpls.glossy)
    radius = np.array([0.25])
    k = 150
    offs, nrm = region_points(rng, radius[0], k, contrib.BOUND_CONE)
    for i, mat in enumerate(MATERIALS[:4]):
        ks = mat.specular[None]
        row = index[[i]]
        centre = Receivers([[0, 0, 0]], [[0, 0, 1]], np.zeros((1, 3)), [[0.2, 0.3, 0.1]], [0],
                           glossy=Lobes([[0, 0, 1]], ks, row, table, [[1, 0, 0]]))
        bound = contrib.contrib_bound_lum_np(centre, radius, vpls, clamp)[0]
        wo = _unit(rng.standard_normal((k, 3)))
        pts = Receivers(offs, nrm, offs, np.tile(centre.brdf, (k, 1)), np.arange(k),
                        glossy=Lobes(wo, np.tile(ks, (k, 1)), np.repeat(row, k), table,
                                     _unit(np.cross(nrm, rng.standard_normal((k, 3))))))
        actual = contrib.contrib_lum_np(pts, vpls, clamp)
        assert np.all(actual <= bound[None] * (1 + 1e-9)), mat.name


def _hemisphere_grid(nz, nphi):
    z = (np.arange(nz) + 0.5) / nz
    ph = (np.arange(nphi) + 0.5) * 2 * np.pi / nphi
    Z, P = np.meshgrid(z, ph, indexing="ij")
    r = np.sqrt(1 - Z ** 2)
    return np.stack([r * np.cos(P), r * np.sin(P), Z], axis=-1).reshape(-1, 3), 2 * np.pi / (nz * nphi)


@pytest.mark.parametrize("dist, au, av, cos_i", [("ggx", 0.05, 0.5, 0.8), ("beckmann", 0.4, 0.1, 0.4),
                                                 ("ggx", 0.02, 0.8, 0.9), ("beckmann", 0.9, 0.02, 0.6)])
def test_sampler_matches_its_pdf_and_albedo(dist, au, av, cos_i):
    """:func:`aic_cl.bsdf.sample_bsdf` of an anisotropic row, its tangent turned 40 degrees
    from the incidence plane: chi-square of 100,000 directions in (cos theta, phi) cells
    against :func:`aic_cl.bsdf.bsdf_pdf` integrated by quadrature (cells with < 5 expected
    merged; p > 1e-4), the pdf integrating to the share of directions above the surface
    (1 %), and the mean weight f cos / pdf equals the directional albedo int f cos dw by the
    same quadrature (within 4 s.e.).  Roughness ratios up to 45; at alpha 1e-3 (the hard
    cases, the kernel tests) no quadrature grid resolves the lobe."""
    m = _aniso("m", dist, au, av)
    table, index = bsdf.material_table([m])
    rng = np.random.default_rng(11)
    k = 100_000
    n = np.tile([0, 0, 1.0], (k, 1))
    tan = np.tile([np.cos(0.7), np.sin(0.7), 0.0], (k, 1))
    wi = np.tile([np.sqrt(1 - cos_i ** 2), 0, cos_i], (k, 1))
    spec = np.tile(m.specular, (k, 1))
    mat = np.full(k, index[0])
    d, thr = bsdf.sample_bsdf(rng, table, mat, n, wi, np.zeros((k, 3)), spec, tan)
    assert np.all(np.isfinite(thr)) and thr.min() >= 0
    thin = min(au, av) < 0.05
    nz, nphi = 20, 40
    dirs, cell = _hemisphere_grid(8 * nz * (4 if thin else 1), 8 * nphi * (4 if thin else 1))
    q = len(dirs)
    args = (np.full(q, index[0]), np.tile([0, 0, 1.0], (q, 1)), np.tile(wi[0], (q, 1)), dirs, np.zeros((q, 3)),
            np.tile(spec[0], (q, 1)))
    pdf = bsdf.bsdf_pdf(table, *args, tangent=np.tile(tan[0], (q, 1)))
    zi = np.minimum((dirs[:, 2] * nz).astype(int), nz - 1)
    pi_ = np.minimum((np.mod(np.arctan2(dirs[:, 1], dirs[:, 0]), 2 * np.pi) / (2 * np.pi) * nphi).astype(int), nphi - 1)
    expected = np.bincount(zi * nphi + pi_, weights=pdf * cell, minlength=nz * nphi) * k
    up = d[:, 2] > 0
    dz = np.minimum((d[up, 2] * nz).astype(int), nz - 1)
    dp = np.minimum((np.mod(np.arctan2(d[up, 1], d[up, 0]), 2 * np.pi) / (2 * np.pi) * nphi).astype(int), nphi - 1)
    observed = np.bincount(dz * nphi + dp, minlength=nz * nphi).astype(float)
    small = expected < 5
    obs, exp = observed[~small], expected[~small]
    if small.any():
        obs, exp = np.append(obs, observed[small].sum()), np.append(exp, expected[small].sum())
    assert abs(exp.sum() / up.sum() - 1) < 0.01  # the pdf integrates to the share above
    exp *= obs.sum() / exp.sum()
    _, p = stats.chisquare(obs, exp)
    assert p > 1e-4, p
    # the lobe is not rotationally symmetric: a tangent turned by 90 degrees gives another histogram
    pdf90 = bsdf.bsdf_pdf(table, *args, tangent=np.tile([-np.sin(0.7), np.cos(0.7), 0.0], (q, 1)))
    e90 = np.bincount(zi * nphi + pi_, weights=pdf90 * cell, minlength=nz * nphi) * k
    _, p90 = stats.chisquare(observed[e90 >= 5], e90[e90 >= 5] * observed[e90 >= 5].sum() / e90[e90 >= 5].sum())
    assert p90 < 1e-6
    f = bsdf.bsdf_eval(table, *args, tangent=np.tile(tan[0], (q, 1)))
    albedo = (f * dirs[:, 2:3]).sum(axis=0) * cell
    assert np.all(albedo <= 1 + 1e-3)
    t, se = thr.mean(axis=0), thr.std(axis=0) / np.sqrt(k)
    assert np.all(np.abs(t - albedo) < 4 * se + 2e-3 * albedo), (t, albedo)


def test_isotropic_rows_ignore_the_tangent():
    """Isotropic and diffuse rows evaluate, sample and bound to the same bits with and
    without tangents, and their table rows keep ALPHA_V = 0 (scenes without an anisotropic
    lobe do not turn the feature on)."""
    iso = MATERIALS[4:]
    table, index = bsdf.material_table(iso)
    assert np.all(table[:, bsdf.ALPHA_V] == 0) and not bsdf.is_anisotropic(table)
    rng = np.random.default_rng(4)
    k = 2000
    n, s = _frames(rng, k)
    w, v = _unit(rng.standard_normal((k, 3))), _unit(rng.standard_normal((k, 3)))
    mat = index[rng.integers(0, len(iso), k)]
    base, spec = rng.random((k, 3)) / np.pi, rng.random((k, 3))
    assert np.array_equal(bsdf.bsdf_eval(table, mat, n, w, v, base, spec),
                          bsdf.bsdf_eval(table, mat, n, w, v, base, spec, tangent=s))
    assert np.array_equal(bsdf.bsdf_pdf(table, mat, n, w, v, base, spec),
                          bsdf.bsdf_pdf(table, mat, n, w, v, base, spec, tangent=s))
    a = bsdf.sample_bsdf(np.random.default_rng(1), table, mat, n, w, base, spec)
    b = bsdf.sample_bsdf(np.random.default_rng(1), table, mat, n, w, base, spec, s)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))


def test_the_feature_follows_the_scene():
    """Only a scene with an anisotropic roughconductor turns ``anisotropic`` on (kernel flag,
    the sidecar's ``features``, tangents on its receivers and VPLs); the isotropic family
    scene does not."""
    import os

    import aic_cl
    from aic_cl.features import scene_features
    from aic_cl.frame import prepare_frame
    from aic_cl.settings import RenderSettings

    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "scenes")
    for name, on in (("roughconductor_aniso", True), ("roughconductor", False)):
        scene = aic_cl.load_scene(os.path.join(here, name + ".xml"), resx=8, resy=8)
        f = scene_features(scene, Clamp("none"))
        assert f.kernel["anisotropic"] is on and f.stats()["anisotropic"] is on
        assert ("-DAIC_ANISOTROPIC" in f.flags) is on
        frame = prepare_frame(scene, RenderSettings(vpls=64, quiet=True))
        try:
            for lobes in (frame.receivers.glossy, frame.vpls.glossy):
                assert (lobes.tangent is not None) is on
                if on:
                    assert np.allclose(np.linalg.norm(lobes.tangent[lobes.material >= 0], axis=1), 1, atol=1e-5)
        finally:
            frame.close()
