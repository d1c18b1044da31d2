"""Rendering methods, built by name from one registry.

A method decides how a receiver's radiance is estimated from the VPLs: where cache
points go, how a receiver's distribution is interpolated from them, and how VPLs are
drawn and weighted.  Each method is a class with a ``name``; a sampled one builds its
cache from the render's :class:`aic_cl.frame.Frame` (``cache(frame) -> Cache``, see
:mod:`aic_cl.methods.base`), the reference has none.
"""

from __future__ import annotations

from ..errors import SettingsError
from .aic import AdaptiveImportanceCaching, AicInsertOnly, AicPlus, AicWeightsOnly
from .ic import ImportanceCaching
from .reference import Reference
from .uniform import UniformMethod

__all__ = ["METHODS", "get_method", "method_names"]

METHODS = {cls.name: cls for cls in (Reference, UniformMethod, ImportanceCaching, AdaptiveImportanceCaching,
                                     AicInsertOnly, AicWeightsOnly, AicPlus)}


def method_names() -> list[str]:
    return sorted(METHODS)


def get_method(name: str):
    """A new instance of the method ``name``; unknown names are a :class:`SettingsError`."""
    try:
        return METHODS[name]()
    except KeyError:
        raise SettingsError(f"unknown method {name!r}; known methods: {', '.join(method_names())}") from None
