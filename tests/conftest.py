import os
import sys


def _pyopencl_test_device() -> str:
    """Kernel tests run on the device the renderer picks (pyopencl's test parametrisation reads
    ``PYOPENCL_TEST``): the first PoCL device that compiles, which need not be the first PoCL
    platform when two PoCL installations sit side by side."""
    try:
        from aic_cl.opencl import pyopencl_test_selector
        return pyopencl_test_selector()
    except Exception:  # noqa: BLE001 - no usable device: the first PoCL platform, whose kernel tests fail
        return "portable"


if "PYOPENCL_TEST" not in os.environ:  # probe the devices only when no choice is given
    os.environ["PYOPENCL_TEST"] = _pyopencl_test_device()
sys.path.insert(0, os.path.dirname(__file__))
