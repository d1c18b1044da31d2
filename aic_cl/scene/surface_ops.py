"""What a material adds beyond its BRDF: a cut-out mask, a perturbed shading normal, a
delta (perfectly specular) BSDF.  Each is None on a material that lacks it.

* :class:`Opacity` (Mitsuba 3's ``mask``): a hit is transparent with probability
  ``1 - opacity``; ``opacity`` is a constant or the luminance of a texture at the hit's uv.
* :class:`NormalPerturbation` (``bumpmap``, ``normalmap``): the shading normal at a hit, from
  a height field's uv gradient times ``scale`` or from a tangent-space normal texture.
* :class:`DeltaBsdf` (``dielectric``, ``thindielectric``, smooth ``conductor``, smooth
  ``plastic``'s coating): camera rays that reach it are reflected and refracted
  (:mod:`aic_cl.specular`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .types import Texture

__all__ = ["Opacity", "NormalPerturbation", "DeltaBsdf", "DELTA_KINDS"]

#: the delta BSDFs the camera chain follows ("coat": smooth plastic's coating, over a base
#: that is a shading point of its own)
DELTA_KINDS = ("dielectric", "thindielectric", "conductor", "coat")

_LUM = np.array([0.2126, 0.7152, 0.0722])


def _r3(v) -> np.ndarray:
    return np.asarray(v, np.float64).reshape(3)


@dataclass(frozen=True, repr=False)
class Opacity:
    """A cut-out mask: ``value`` in [0, 1] (1 opaque), or ``texture`` whose luminance is it."""

    value: float = 1.0
    texture: Texture | None = None

    def __repr__(self):
        return f"Opacity({self.texture!r})" if self.texture is not None else f"Opacity({self.value:g})"

    def lookup(self, uv: np.ndarray) -> np.ndarray:
        """(n,) float64 opacity at texture coordinates ``uv`` (n, 2), clipped to [0, 1]."""
        if self.texture is None:
            return np.full(len(uv), float(self.value))
        return np.clip(self.texture.lookup(uv).astype(np.float64) @ _LUM, 0.0, 1.0)


@dataclass(frozen=True, repr=False)
class NormalPerturbation:
    """``kind`` ``"bumpmap"`` (``texture`` a height field, its luminance times ``scale``) or
    ``"normalmap"`` (``texture`` RGB in [0, 1] is the tangent-space normal ``2 rgb - 1``)."""

    kind: str
    texture: Texture
    scale: float = 1.0

    def __post_init__(self):
        if self.kind not in ("bumpmap", "normalmap"):
            raise ValueError(f"unknown normal perturbation {self.kind!r} (bumpmap, normalmap)")

    def __repr__(self):
        return f"NormalPerturbation({self.kind}, {self.texture!r}, scale={self.scale:g})"


@dataclass(frozen=True, repr=False)
class DeltaBsdf:
    """A perfectly specular BSDF (Mitsuba 3's definitions, :mod:`aic_cl.specular`).

    ``kind``: ``"dielectric"`` (``eta`` = int_ior / ext_ior, reflection and refraction),
    ``"thindielectric"`` (a thin slab of relative index ``eta``: reflection and straight
    transmission, with the slab's inter-reflections), ``"conductor"`` (reflection only, the
    complex Fresnel of ``eta_c + i k``, both (3,)), ``"coat"`` (smooth plastic: the dielectric
    Fresnel reflection of ``eta``; the hit is also a shading point of the material's
    diffuse base, without its specular lobe).  ``reflectance`` / ``transmittance``
    (3,) are Mitsuba's ``specular_reflectance`` / ``specular_transmittance`` factors.
    """

    kind: str
    eta: float = 1.5046
    reflectance: np.ndarray = field(default_factory=lambda: np.ones(3))
    transmittance: np.ndarray = field(default_factory=lambda: np.ones(3))
    eta_c: np.ndarray = field(default_factory=lambda: np.zeros(3))
    k: np.ndarray = field(default_factory=lambda: np.ones(3))

    def __post_init__(self):
        if self.kind not in DELTA_KINDS:
            raise ValueError(f"unknown delta bsdf {self.kind!r} ({', '.join(DELTA_KINDS)})")
        if not (self.eta > 0):
            raise ValueError(f"delta bsdf: eta {self.eta} must be positive")
        for name in ("reflectance", "transmittance", "eta_c", "k"):
            object.__setattr__(self, name, _r3(getattr(self, name)))

    def __repr__(self):
        if self.kind == "conductor":
            return f"DeltaBsdf(conductor, eta={self.eta_c.round(4).tolist()}, k={self.k.round(4).tolist()})"
        return f"DeltaBsdf({self.kind}, eta={self.eta:.4g})"
