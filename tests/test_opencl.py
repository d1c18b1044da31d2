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


@pytest.mark.parametrize("clamp, omni", list(itertools.product(
    [Clamp("rmin", 0.1), Clamp("gmax", 5.0), Clamp("none")], [False, True])))
def test_every_kernel_builds(ctx_factory, clamp, omni):
    ctx = ctx_factory()
    flags = opencl.flags_from_features({**clamp.features, "omni_vpls": omni})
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
