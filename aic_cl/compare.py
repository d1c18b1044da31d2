"""``aic-compare``'s API under its first module name: the public names of :mod:`aic_cl.report`."""

from . import report as _report
from .report import __all__  # noqa: F401


def __getattr__(name):  # looked up at each access, so REFERENCE_RENDERS stays a live count
    if name in __all__:
        return getattr(_report, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
