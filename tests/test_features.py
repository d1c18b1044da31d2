"""Feature specialisation: the scene decides the kernel flags and stages; a general build
renders a diffuse scene exactly as its specialised build; surfaces the method does not model."""

import numpy as np
import pytest

import aic_cl
from aic_cl import opencl
from aic_cl.errors import SettingsError
from aic_cl.features import FORCE_ENV, KERNEL_FEATURES, scene_features
from aic_cl.points import Clamp

from aic_cl.scene import DirectionalLight, SpotLight

from _scenes import glossy_scene, occluded_scene, plane_scene, plane_with_point_light


def spot_and_sun(res=10):
    """A diffuse plane under a spot light and a sun: the lights' kinds without glossy code."""
    return plane_scene(res=res, spot_lights=(SpotLight((0.3, 0, 1.5), (0, 0, -1), (3, 3, 3)),),
                       directional_lights=(DirectionalLight((0.2, 0.1, -1), (0.5, 0.5, 0.5)),)).replace(max_depth=3)


@pytest.fixture
def kernel_builds(monkeypatch):
    """Every (stem, flags) a launcher asks :func:`aic_cl.opencl.kernel` for."""
    seen = []
    real = opencl.kernel

    def spy(ctx, stem, name, flags=()):
        seen.append((stem, name, tuple(flags)))
        return real(ctx, stem, name, flags)

    monkeypatch.setattr(opencl, "kernel", spy)
    return seen


def test_diffuse_scene_builds_no_glossy_code(kernel_builds):
    r = aic_cl.render(occluded_scene(res=8), method="ic", vpls=100, cache_points=10, spp=2)
    vpl_kernels = [b for b in kernel_builds if b[0] in ("contrib", "sample") and b[1] != "accumulate"]
    # a diffuse build takes the contribution kernels of four VPLs per work-item (cl/contrib.cl)
    assert {b[1] for b in vpl_kernels} >= {"contrib_lum4", "contrib_bound_lum4", "sample_vpls"}
    assert not any("-DAIC_GLOSSY" in b[2] or "-DAIC_OMNI_VPLS" in b[2] for b in kernel_builds)
    assert all(any(f.startswith("-DAIC_CLAMP_RMIN=") for f in b[2]) for b in vpl_kernels)
    f = r.stats["features"]
    assert f["materials"] == ["diffuse"] and not f["glossy"] and f["forced"] == []
    assert f["kernel_flags"] == [b for b in vpl_kernels[0][2] if b.startswith("-DAIC_CLAMP")]
    assert r.vpls.glossy is None  # no lobes traced or stored either


def test_glossy_and_point_light_scenes_build_what_they_need(kernel_builds):
    aic_cl.render(glossy_scene(res=6), vpls=50)
    assert all("-DAIC_GLOSSY" in b[2] and "-DAIC_OMNI_VPLS" not in b[2] for b in kernel_builds if b[0] == "contrib")
    kernel_builds.clear()
    r = aic_cl.render(plane_with_point_light(res=6), vpls=50)
    assert all("-DAIC_OMNI_VPLS" in b[2] and "-DAIC_GLOSSY" not in b[2] for b in kernel_builds if b[0] == "contrib")
    assert r.stats["features"]["point_lights"] and r.stats["features"]["bounces"] == 0


@pytest.mark.parametrize("method", ["reference", "uniform", "ic", "aic"])
@pytest.mark.parametrize("make", [occluded_scene, plane_with_point_light, spot_and_sun], ids=["area", "point", "lights"])
def test_general_build_renders_a_diffuse_scene_bitwise_as_the_specialised_one(monkeypatch, method, make):
    """Tolerance: none.  Zero lobes add exactly 0.0 and the glossy code multiplies in the
    diffuse code's order (cl/geometry.h), the omni branch is not taken for surface VPLs,
    so every float32 operation on the diffuse terms is the same."""
    scene = make(res=10)
    kw = dict(vpls=150, cache_points=12, spp=4, seed=2) if method != "reference" else dict(vpls=150)
    special = aic_cl.render(scene, method=method, **kw)
    monkeypatch.setenv(FORCE_ENV, "all")
    general = aic_cl.render(scene, method=method, **kw)
    assert "-DAIC_GLOSSY" in general.stats["features"]["kernel_flags"]
    assert "-DAIC_GLOSSY" not in special.stats["features"]["kernel_flags"]
    assert general.stats["features"]["forced"] == list(KERNEL_FEATURES)
    assert special.image.max() > 0 and np.array_equal(special.image, general.image)


def test_forced_features_are_checked(monkeypatch):
    monkeypatch.setenv(FORCE_ENV, "glossy, sparkles")
    with pytest.raises(SettingsError, match=f"{FORCE_ENV}.*sparkles.*known: glossy, microfacet, anisotropic, omni_vpls"):
        aic_cl.render(occluded_scene(res=4), vpls=10)
    monkeypatch.setenv(FORCE_ENV, "glossy")
    f = scene_features(occluded_scene(res=4), Clamp("none"))
    assert f.kernel == {"glossy": True, "microfacet": False, "anisotropic": False, "omni_vpls": False,
                        "spot_vpls": False, "directional_vpls": False, "depth_limit": False}
    assert f.flags == ("-DAIC_GLOSSY",)
    monkeypatch.setenv(FORCE_ENV, "anisotropic")  # anisotropic lobes are microfacet lobes
    assert scene_features(occluded_scene(res=4), Clamp("none")).flags == ("-DAIC_ANISOTROPIC", "-DAIC_GLOSSY",
                                                                          "-DAIC_MICROFACET")
    monkeypatch.setenv(FORCE_ENV, "spot_vpls")  # spot VPLs are omni VPLs with a falloff
    assert scene_features(occluded_scene(res=4), Clamp("none")).flags == ("-DAIC_OMNI_VPLS", "-DAIC_SPOT_VPLS")


def test_no_light_paths_at_max_depth_one():
    r = aic_cl.render(occluded_scene(res=6, max_depth=1), method="ic", vpls=10, cache_points=4, spp=1)
    assert "vpls" not in r.stats["stages"] and not r.stats["features"]["vpl_stage"] and r.stats["vpls"] == 0


DIELECTRIC = """<scene version="3.0.0">
  <sensor type="perspective">
    <float name="fov" value="60"/>
    <transform name="to_world"><lookat origin="0, -3, 2" target="0, 0, 0" up="0, 0, 1"/></transform>
    <film type="hdrfilm"><integer name="width" value="12"/><integer name="height" value="12"/></film>
  </sensor>
  <shape type="rectangle"><transform name="to_world"><scale value="3"/></transform>
    <bsdf type="diffuse"><rgb name="reflectance" value="0.6"/></bsdf></shape>
  <shape type="sphere"><point name="center" x="0" y="0" z="0.6"/><float name="radius" value="0.5"/>
    <bsdf type="dielectric"><float name="int_ior" value="1.5"/></bsdf></shape>
  <shape type="cube"><transform name="to_world"><scale value="0.3"/><translate x="1" z="0.3"/></transform>
    <bsdf type="thindielectric"/></shape>
  <shape type="rectangle"><transform name="to_world"><scale value="0.5"/><rotate x="1" angle="180"/>
    <translate z="2.5"/></transform><emitter type="area"><rgb name="radiance" value="10"/></emitter></shape>
</scene>"""


def test_dielectrics_load_with_a_warning_and_camera_rays_follow_them(tmp_path):
    p = tmp_path / "glass.xml"
    p.write_text(DIELECTRIC)
    scene = aic_cl.load_scene(str(p))
    assert any("'dielectric'" in w and "follow it" in w and "caustics" in w for w in scene.warnings)
    assert any("'thindielectric'" in w for w in scene.warnings)
    assert {m.delta_bsdf.kind for m in scene.materials if m.delta_bsdf is not None} == {"dielectric", "thindielectric"}
    for method in ("reference", "ic"):
        res = aic_cl.render(scene, method=method, vpls=100, cache_points=8, spp=2)
        assert np.all(np.isfinite(res.image)) and res.image.max() > 0
        assert res.stats["features"]["specular_chain"] and not res.stats["features"]["mask"]


@pytest.mark.parametrize("max_depth, on", [(-1, False), (2, False), (3, True), (6, True)])
def test_depth_limit_only_behind_a_chain_at_a_bounded_depth(max_depth, on):
    """``depth_limit`` is on for a scene with a specular chain at max_depth >= 3 only; a scene
    without delta surfaces never has it, and its receivers carry no limits."""
    from _specular_scenes import mirror_scenes
    mirror, direct = (s.replace(max_depth=max_depth) for s in mirror_scenes(res=4))
    f = scene_features(mirror, Clamp("none"), force=())
    assert f.kernel["depth_limit"] == on and ("-DAIC_DEPTH_LIMIT" in f.flags) == on
    assert f.stats()["depth_limit"] == on
    assert not scene_features(direct, Clamp("none"), force=()).kernel["depth_limit"]
    r = aic_cl.render(mirror, vpls=8)
    assert r.stats["features"]["depth_limit"] == on
