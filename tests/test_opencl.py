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


_FMATH_TEST = r"""
#include "fmath.h"
__kernel void fmath_pairs(const int n, __global const float *restrict x, __global const float *restrict y,
                          __global const float *restrict z, __global float *restrict out)
{
    const int i = get_global_id(0);
    if (i >= n)
        return;
    const float a = x[i], b = y[i], c = z[i];
    const float3 v = (float3)(a, b, c), w = (float3)(c, a, b);
    __global float *o = out + 16 * i;
    o[0] = dot(v, w);             o[1] = aic_dot3(v, w);
    o[2] = length(v);             o[3] = aic_length3s(a, b, c);
    o[4] = sqrt(a);               o[5] = aic_sqrt(a);
    o[6] = fmax(a, b);            o[7] = aic_fmax(a, b);
    o[8] = fmin(a, b);            o[9] = aic_fmin(a, b);
    o[10] = clamp(a, -1.0f, 1.0f); o[11] = aic_clamp(a, -1.0f, 1.0f);
    o[12] = fabs(a);              o[13] = aic_fabs(a);
    o[14] = (float)min((int)a, (int)b); o[15] = (float)aic_min((int)a, (int)b);
}
"""


def test_fmath_equals_builtins(ctx_factory):
    """cl/fmath.h's inline forms return the builtins' bits, on every pair of special values
    (signed zeros, subnormals, infinities, NaN, extremes) and on random values over 80
    decades, where length's rescaling for under- and overflowing squares shows."""
    import numpy as np
    import pyopencl.array as cla

    ctx = ctx_factory()
    queue = cl.CommandQueue(ctx)
    special = np.array([0.0, -0.0, 1e-45, -1e-45, 1e-38, 1.0, -1.0, 0.5, -2.5, 3.4e38, -3.4e38,
                        np.inf, -np.inf, np.nan], np.float32)
    rng = np.random.default_rng(5)
    k = 200_000
    with np.errstate(over="ignore"):  # values beyond float32 become infinities: inputs like any other
        rand = (rng.standard_normal((3, k)) * 10.0 ** rng.uniform(-40, 40, (3, k))).astype(np.float32)
    x = np.concatenate([np.repeat(special, len(special)), rand[0]])
    y = np.concatenate([np.tile(special, len(special)), rand[1]])
    z = np.concatenate([np.roll(np.tile(special, len(special)), 3), rand[2]])
    n = len(x)
    prg = cl.Program(ctx, _FMATH_TEST).build(options=["-I", opencl.cl_dir()])
    xd, yd, zd = (cla.to_device(queue, a) for a in (x, y, z))
    out = cla.empty(queue, (16 * n,), np.float32)
    prg.fmath_pairs(queue, (n,), None, np.int32(n), xd.data, yd.data, zd.data, out.data)
    got = out.get().reshape(n, 16)
    names = ["dot", "length", "sqrt", "fmax", "fmin", "clamp", "fabs", "min"]
    for c, name in enumerate(names):
        builtin, inline = got[:, 2 * c], got[:, 2 * c + 1]
        both_nan = np.isnan(builtin) & np.isnan(inline)
        differ = (builtin.view(np.uint32) != inline.view(np.uint32)) & ~both_nan
        assert not differ.any(), (name, x[differ][:4], y[differ][:4], builtin[differ][:4], inline[differ][:4])


def test_run_gives_arguments_the_kernels_types(ctx_factory):
    """One call per launch: Python and numpy scalars become the parameters' types, host
    arrays become device copies of the parameters' element types, device arrays pass."""
    import numpy as np
    import pyopencl.array as cla

    from aic_cl import rng

    queue = cl.CommandQueue(ctx_factory())
    for n in (1, 255, 256, 257, 1019, 4099):
        pixel = np.arange(n, dtype=np.int64) * 7919  # int64 on the host, uint on the device
        want = rng.rng_words_np(2**32 - 1, pixel, 3, 5)
        out = cla.empty(queue, (n, 4), np.uint32)
        assert opencl.run(queue, "rng", "rng_fill", n, 2**32 - 1, np.uint32(5), n, pixel, np.full(n, 3), out)
        np.testing.assert_array_equal(out.get(), want)
        out2 = cla.empty(queue, (n, 4), np.uint32)
        opencl.run(queue, "rng", "rng_fill", (n,), np.int64(2**32 - 1), 5, np.int32(n),
                   cla.to_device(queue, pixel.astype(np.uint32)), np.full(n, 3, np.uint8), out2, local=(8,))
        np.testing.assert_array_equal(out2.get(), want)


def test_run_launches_nothing_for_no_work_items(ctx_factory):
    import numpy as np
    import pyopencl.array as cla

    queue = cl.CommandQueue(ctx_factory())
    out = cla.empty(queue, (0, 4), np.uint32)
    assert opencl.run(queue, "rng", "rng_fill", 0, 1, 2, 0, np.zeros(0), np.zeros(0), out) is None
    assert opencl.run(queue, "cdf", "cdf_guide", (0, 5), 0, 0, 1, None, None) is None


def test_run_refuses_what_the_kernel_does_not_take(ctx_factory):
    import numpy as np
    import pyopencl.array as cla

    queue = cl.CommandQueue(ctx_factory())
    out = cla.empty(queue, (4,), np.uint32)
    one = np.zeros(1, np.uint32)
    args = [1, 2, 1, one, one, out]
    opencl.run(queue, "rng", "rng_fill", 1, *args).wait()
    with pytest.raises(TypeError, match="takes 6 arguments"):
        opencl.run(queue, "rng", "rng_fill", 1, *args[:-1])
    with pytest.raises(TypeError, match="out is written by the kernel"):
        opencl.run(queue, "rng", "rng_fill", 1, *args[:-1], np.zeros(4, np.uint32))
    with pytest.raises(TypeError, match="n is a int32, not float"):
        opencl.run(queue, "rng", "rng_fill", 1, 1, 2, 1.0, one, one, out)
    with pytest.raises(OverflowError, match="seed = -1"):
        opencl.run(queue, "rng", "rng_fill", 1, -1, 2, 1, one, one, out)
    with pytest.raises(TypeError, match="uint32 elements, not a float32 array"):
        opencl.run(queue, "rng", "rng_fill", 1, 1, 2, 1, cla.zeros(queue, 1, np.float32), one, out)


_REAL_PROBE = opencl._probe_failure


def _fresh_default_device(monkeypatch, failing):
    """:func:`opencl.default_device` computed again with the probe build failing on ``failing``
    (a predicate of the device); its memo is cleared again afterwards, so the next call probes
    the real devices."""
    real = _REAL_PROBE
    monkeypatch.setattr(opencl, "_probe_failure",
                        lambda dev: "error: unknown target CPU 'generic'" if failing(dev) else real(dev))
    opencl.default_device.cache_clear()
    try:
        return opencl.default_device()
    finally:
        opencl.default_device.cache_clear()


def test_a_device_that_cannot_compile_is_passed_over(monkeypatch):
    candidates = opencl._candidates(cl.get_platforms())
    first = candidates[0]
    others = [d for d in candidates[1:] if _REAL_PROBE(d) is None]
    failing_first = lambda dev: dev.int_ptr == first.int_ptr  # noqa: E731
    if others:
        assert _fresh_default_device(monkeypatch, failing_first).int_ptr == others[0].int_ptr
    else:
        with pytest.raises(aic_cl.AicError):
            _fresh_default_device(monkeypatch, failing_first)
    # with no failure forced, the renderer's device is the first candidate that really compiles
    works = [d for d in candidates if _REAL_PROBE(d) is None]
    assert _fresh_default_device(monkeypatch, lambda dev: False).int_ptr == works[0].int_ptr


def test_no_device_that_compiles_is_one_clear_error(monkeypatch):
    with pytest.raises(aic_cl.AicError) as err:
        _fresh_default_device(monkeypatch, lambda dev: True)
    text = str(err.value)
    assert "can compile" in text and "unknown target CPU 'generic'" in text
    assert "pocl-opencl-icd" in text and "PYOPENCL_CTX" in text


def test_the_probe_reports_the_compilers_reason(monkeypatch):
    dev = opencl.default_device()
    assert opencl._probe_failure(dev) is None
    monkeypatch.setattr(opencl, "_PROBE", "__kernel void f(__global float *a) { a[0] = undeclared; }")
    why = opencl._probe_failure(dev)
    assert why and "undeclared" in why and "error" in why.lower()


def test_pyopencl_ctx_naming_no_device_is_one_clear_error(monkeypatch):
    monkeypatch.setenv("PYOPENCL_CTX", "97")
    monkeypatch.delenv("PYOPENCL_TEST", raising=False)  # pyopencl lets it override PYOPENCL_CTX
    opencl.get_context.cache_clear()
    try:
        with pytest.raises(aic_cl.AicError, match="PYOPENCL_CTX=.97."):
            opencl.get_context()
    finally:
        opencl.get_context.cache_clear()


def test_kernel_tests_run_on_the_renderers_device():
    # conftest sets PYOPENCL_TEST from the renderer's choice, so the twins are tested where the renderer runs
    from pyopencl.tools import get_test_platforms_and_devices
    [(_, devs)] = get_test_platforms_and_devices()
    assert [d.int_ptr for d in devs] == [opencl.get_context().devices[0].int_ptr]
