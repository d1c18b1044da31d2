"""The installed package finds its kernels and every kernel builds under every feature combination."""

import glob
import itertools
import os

import pyopencl as cl
import pytest
from pyopencl.tools import pytest_generate_tests_for_pyopencl as pytest_generate_tests  # noqa: F401

import aic_cl
from aic_cl import opencl
from aic_cl.points import Clamp


def test_kernel_sources_ship_with_the_package():
    folder = opencl.cl_dir()
    assert os.path.isfile(os.path.join(folder, "contrib.cl"))
    assert os.path.isfile(os.path.join(folder, "geometry.h"))
    assert os.path.isfile(aic_cl.bundled_scene("cornell-box"))


@pytest.mark.parametrize("clamp, omni, glossy", [(c, o, False) for c, o in itertools.product(
    [Clamp("rmin", 0.1), Clamp("gmax", 5.0), Clamp("none")], [False, True])]
    + [(Clamp("rmin", 0.1), False, True), (Clamp("none"), True, True)])
def test_every_kernel_builds(ctx_factory, clamp, omni, glossy):
    ctx = ctx_factory()
    flags = opencl.flags_from_features({**clamp.features, "omni_vpls": omni, "glossy": glossy})
    for path in glob.glob(os.path.join(opencl.cl_dir(), "*.cl")):
        stem = os.path.splitext(os.path.basename(path))[0]
        prg = opencl.build_program(ctx, stem, flags)
        assert prg.get_info(cl.program_info.NUM_KERNELS) >= 1


def test_flags_from_features():
    assert opencl.flags_from_features({"omni_vpls": True, "glossy": False, "clamp_rmin": "0.01f"}) == (
        "-DAIC_CLAMP_RMIN=0.01f", "-DAIC_OMNI_VPLS")


def test_programs_and_kernels_are_memoised(ctx_factory):
    ctx = ctx_factory()
    assert opencl.build_program(ctx, "contrib") is opencl.build_program(ctx, "contrib")
    assert opencl.kernel(ctx, "contrib", "contrib_lum") is opencl.kernel(ctx, "contrib", "contrib_lum")


def test_every_subpackage_is_installed():
    """setup.cfg lists packages by hand (cl/ and scenes/ are mapped in): none may be missing."""
    import configparser
    import pathlib

    root = pathlib.Path(__file__).resolve().parent.parent
    cfg = configparser.ConfigParser()
    if not cfg.read(root / "setup.cfg"):
        pytest.skip("not run from a checkout")
    listed = set(cfg["options"]["packages"].split())
    found = {".".join(p.parent.relative_to(root).parts) for p in (root / "aic_cl").rglob("__init__.py")}
    assert found <= listed, f"packages missing from setup.cfg: {sorted(found - listed)}"
