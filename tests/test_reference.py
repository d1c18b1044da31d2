"""The all-VPL reference against closed forms: a point light over a plane, a disk light, the furnace."""

import numpy as np
import pytest

import aic_cl
from aic_cl.scene import Material

from _scenes import closed_box, lookat, make_scene, plane_points, plane_with_point_light, quad
from aic_cl.scene import Camera


@pytest.mark.parametrize("clamp_mode", ["none", "rmin"])
def test_point_light_over_diffuse_plane(clamp_mode):
    """L = (rho / pi) I cos(theta) / r^2 at every pixel: exact, whatever the VPL count."""
    scene = plane_with_point_light(albedo=0.6, height=1.0, intensity=(2, 3, 4), res=33)
    res = aic_cl.render(scene, vpls=5, clamp_mode=clamp_mode, clamp=0.5 if clamp_mode == "rmin" else None)
    p = plane_points(scene)
    to_light = np.array([0, 0, 1.0]) - p
    r2 = (to_light**2).sum(axis=1)
    cos = to_light[:, 2] / np.sqrt(r2)
    r2_bounded = np.maximum(r2, 0.25) if clamp_mode == "rmin" else r2
    expect = 0.6 / np.pi * np.array([2, 3, 4.0]) * (cos / r2_bounded)[:, None]
    np.testing.assert_allclose(res.image.reshape(-1, 3), expect, rtol=2e-6)
    assert res.stats["rays"]["shadow"] == 33 * 33 * 5


def test_point_light_shadow_of_an_occluder():
    """A small square between the light and the plane: exactly the pixels under its shadow go black."""
    scene = plane_with_point_light(res=41)
    occluder = quad((0, 0, 0.5), (0.25, 0, 0), (0, 0.25, 0))
    tris = np.concatenate([np.array(quad((0, 0, 0), (2, 0, 0), (0, 2, 0))), occluder])
    mat = Material("plane", reflectance=np.full(3, 0.6), twosided=True)
    s2 = make_scene(tris, [mat], [0, 0, 0, 0], point_lights=scene.point_lights, camera=scene.camera, max_depth=2)
    img = aic_cl.render(s2, vpls=1, clamp_mode="none").image.reshape(-1, 3)
    p = plane_points(s2)
    # the occluder at z = 0.5 with half-size 0.25 shadows |x|, |y| < 0.5 on the plane (light at z = 1);
    # pixels seeing the occluder itself (|x|, |y| < 0.25 * 3 / 2.5 on the plane) are lit: leave them out
    under = (np.abs(p[:, 0]) < 0.32) & (np.abs(p[:, 1]) < 0.32)
    shadow = (np.abs(p[:, 0]) < 0.5 - 0.02) & (np.abs(p[:, 1]) < 0.5 - 0.02) & ~under
    lit = (np.abs(p[:, 0]) > 0.5 + 0.02) | (np.abs(p[:, 1]) > 0.5 + 0.02)
    assert shadow.sum() > 50 and np.all(img[shadow] == 0)
    assert np.all(img[lit].min(axis=1) > 0)


def test_disk_light_irradiance_converges():
    """A small square light facing a plane: the VPL sum at the centre pixel against the exact
    form factor, within 4 standard errors of the VPL estimate (computed from the VPLs)."""
    h, a, le = 1.0, 0.3, 5.0
    light = quad((0, 0, h), (0, a, 0), (a, 0, 0))  # front side -z: faces the plane
    plane = quad((0, 0, 0), (3, 0, 0), (0, 3, 0))
    cam = Camera(lookat((0, 0, 0.5), (0, 0, 0), (0, 1, 0)), fov_x=1.0, width=1, height=1, near=1e-3)
    scene = make_scene(np.concatenate([plane, light]), [Material("m", reflectance=np.ones(3))], [0] * 4,
                       tri_emission=np.array([[0] * 3] * 2 + [[le] * 3] * 2), camera=cam, max_depth=2)
    n = 20000
    res = aic_cl.render(scene, vpls=n, clamp_mode="none")
    # exact: irradiance at the centre under a square of half-size a at height h (point-to-polygon form factor)
    x = a / np.sqrt(a * a + h * h)
    ff = 4 * (1 / (2 * np.pi)) * 2 * (x * np.arctan(a / np.sqrt(a * a + h * h)))  # 8 edge terms, by symmetry
    expect = le * ff  # radiance = (rho / pi) * E = (1/pi) * pi * Le * F
    # VPL standard error: per-VPL contributions are Le * A * cos^2 / r^2 / pi over uniform points
    rng = np.random.default_rng(5)
    q = rng.uniform(-a, a, (200000, 2))
    r2 = (q**2).sum(1) + h * h
    c = le * (2 * a) ** 2 * h**2 / (np.pi * r2 * r2)  # Le * area * cos_x * cos_y / (pi r^2)
    assert c.mean() == pytest.approx(expect, rel=1e-2)  # the formula above is the integral of these
    se = c.std() / np.sqrt(n)
    assert abs(res.image[0, 0, 0] - expect) < 4 * se


@pytest.mark.parametrize("max_depth", [2, 3, 5, -1])
def test_furnace(max_depth):
    """Inside a closed emitting box of albedo a, radiance is Le * sum_{k<D} a^k (1/(1-a) unbounded).

    With the bound off the estimate is unbiased for every VPL set; the mean over 6 VPL seeds
    at 16x16 pixels has a standard error of about 0.1 % (measured), so 1 % is ~8 sigma.
    """
    a, le = 0.5, 1.0
    scene = closed_box(albedo=a, radiance=le, max_depth=max_depth, res=16)
    expect = le * (1 / (1 - a) if max_depth < 0 else sum(a**k for k in range(max_depth)))
    means = [aic_cl.render(scene, vpls=3000, vpl_seed=s, clamp_mode="none").image.mean() for s in range(6)]
    assert np.mean(means) == pytest.approx(expect, rel=1e-2)
    if max_depth < 0:  # the truncation of the unbounded sum is invisible
        assert np.mean(means) == pytest.approx(1 / (1 - a), rel=1e-2)


def test_furnace_rmin_bound_only_loses_energy():
    """The r_min bound clips energy near creases and corners: darker, never brighter, and only a little."""
    scene = closed_box(albedo=0.5, max_depth=3, res=16)
    free = aic_cl.render(scene, vpls=3000, clamp_mode="none").image
    bounded = aic_cl.render(scene, vpls=3000, clamp_mode="rmin").image
    assert np.all(bounded <= free * (1 + 1e-5))
    assert 0.97 < bounded.mean() / free.mean() < 1.0


def test_max_depth_zero_and_one():
    scene = closed_box(max_depth=1, res=8)
    img = aic_cl.render(scene, vpls=100).image
    np.testing.assert_allclose(img, 1.0)  # emitters seen directly only
    assert aic_cl.render(scene.replace(max_depth=0), vpls=100).image.max() == 0
