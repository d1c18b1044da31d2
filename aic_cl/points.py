"""The two point sets every stage passes around: receivers (shading points) and VPLs.

Both are structure-of-arrays in float32, in world space.  Normals are unit length and
*oriented*: a receiver's normal faces the viewer's side of its surface, a VPL's normal
faces the side its light leaves from, so every cosine is simply clamped at zero.
``ray_origin`` / ``ray_target`` are the positions pushed off the surface along the
oriented geometric normal, the ends of shadow rays (see :mod:`aic_cl.embree`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Receivers", "VPLs", "Lobes", "Clamp"]

_LUMINANCE = np.array([0.2126, 0.7152, 0.0722])  # as aic_cl.contrib.LUMINANCE


def _f32(a, shape_tail):
    a = np.ascontiguousarray(a, dtype=np.float32)
    if a.shape[1:] != shape_tail:
        raise ValueError(f"expected shape (n, {', '.join(map(str, shape_tail))}), got {a.shape}")
    return a


@dataclass(frozen=True, repr=False)
class Receivers:
    """Shading points.

    position, normal, ray_origin : (n, 3) float32
    brdf : (n, 3) float32, the diffuse BRDF value albedo / pi (1/sr); zero where the
        surface is black from this side (one-sided material seen from the back).
    pixel : (n,) int64, flat pixel index (row-major) the point shades.
    glossy : :class:`Lobes` of the receivers (``w`` = unit direction to the viewer), or
        None when the scene has no glossy material.  The BRDF towards the viewer is then
        ``brdf + spec * (e + 2) / (2 pi) max(0, reflect(w, normal) . wi)^e``.
    """

    position: np.ndarray
    normal: np.ndarray
    ray_origin: np.ndarray
    brdf: np.ndarray
    pixel: np.ndarray
    glossy: "Lobes | None" = None

    def __post_init__(self):
        for name in ("position", "normal", "ray_origin", "brdf"):
            object.__setattr__(self, name, _f32(getattr(self, name), (3,)))
        object.__setattr__(self, "pixel", np.ascontiguousarray(self.pixel, dtype=np.int64))
        _check_lobes(self.glossy, len(self))

    def __len__(self) -> int:
        return int(self.position.shape[0])

    def __repr__(self) -> str:
        return f"Receivers(n={len(self)})"

    def take(self, idx) -> "Receivers":
        """The subset ``idx`` (a slice, index array or mask)."""
        return Receivers(self.position[idx], self.normal[idx], self.ray_origin[idx], self.brdf[idx], self.pixel[idx],
                         None if self.glossy is None else self.glossy.take(idx))


@dataclass(frozen=True, repr=False)
class VPLs:
    """Virtual point lights.

    position, normal, ray_target : (n, 3) float32
    weight : (n, 3) float32, W: the radiant intensity per unit cosine the VPL sends,
        i.e. path flux times the BRDF at the VPL (rho / pi for a diffuse bounce, 1 / pi
        for a point on a diffuse emitter) divided by the number of light paths.  The
        contribution at a receiver is ``W * G * f_receiver * V``.
    omni : (n,) bool, True for point-light VPLs (no cosine at the VPL; ``normal`` unused).
    depth : (n,) int8, 0 for emission VPLs, k for the k-th bounce.
    glossy : :class:`Lobes` of the VPLs, or None when the scene has no glossy material.
        ``w`` is the unit direction the light path arrived from (towards its previous
        vertex) and ``spec`` the path flux times ks per path count, *without* the lobe,
        which the kernels evaluate towards each receiver: the VPL sends
        ``weight + spec * (e + 2) / (2 pi) max(0, reflect(w, normal) . wo)^e`` towards
        ``wo``.  Diffuse VPLs have ``spec`` 0, so their ``weight`` keeps its meaning.
    """

    position: np.ndarray
    normal: np.ndarray
    ray_target: np.ndarray
    weight: np.ndarray
    omni: np.ndarray
    depth: np.ndarray
    paths: int = 0
    glossy: "Lobes | None" = None

    def __post_init__(self):
        for name in ("position", "normal", "ray_target", "weight"):
            object.__setattr__(self, name, _f32(getattr(self, name), (3,)))
        object.__setattr__(self, "omni", np.ascontiguousarray(self.omni, dtype=bool))
        object.__setattr__(self, "depth", np.ascontiguousarray(self.depth, dtype=np.int8))
        _check_lobes(self.glossy, len(self))

    def __len__(self) -> int:
        return int(self.position.shape[0])

    def __repr__(self) -> str:
        return f"VPLs(n={len(self)}, paths={self.paths}, max_depth={int(self.depth.max(initial=0))})"

    def take(self, idx) -> "VPLs":
        return VPLs(self.position[idx], self.normal[idx], self.ray_target[idx], self.weight[idx],
                    self.omni[idx], self.depth[idx], self.paths,
                    None if self.glossy is None else self.glossy.take(idx))

    @property
    def has_omni(self) -> bool:
        return bool(self.omni.any())

    def power(self) -> np.ndarray:
        """(n,) float64, proportional to the power each VPL sends: Y(W) (x4 for point lights,
        which spread it over 4 pi rather than pi), plus Y(S) / pi for a glossy lobe (a
        lobe sends at most S, a diffuse VPL pi W)."""
        y = self.weight.astype(np.float64) @ _LUMINANCE
        p = y * np.where(self.omni, 4.0, 1.0)
        if self.glossy is not None:
            p = p + (self.glossy.spec.astype(np.float64) @ _LUMINANCE) / np.pi
        return p


@dataclass(frozen=True, repr=False)
class Lobes:
    """Normalised Phong lobes at a point set (receivers or VPLs), see docs/DESIGN.md.

    w : (n, 3) float32 unit direction whose mirror image about the point's normal is the
        lobe's axis (receivers: towards the viewer; VPLs: towards the light's previous vertex)
    spec : (n, 3) float32 lobe weight (receivers: ks; VPLs: path flux x ks / paths); 0
        for diffuse points
    exponent : (n,) float32 Phong exponent (0 for diffuse points)
    """

    w: np.ndarray
    spec: np.ndarray
    exponent: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "w", _f32(self.w, (3,)))
        object.__setattr__(self, "spec", _f32(self.spec, (3,)))
        object.__setattr__(self, "exponent", np.ascontiguousarray(self.exponent, dtype=np.float32).reshape(-1))

    def __len__(self) -> int:
        return int(self.w.shape[0])

    def __repr__(self) -> str:
        return f"Lobes(n={len(self)}, glossy={int(self.spec.any(axis=1).sum())})"

    def take(self, idx) -> "Lobes":
        return Lobes(self.w[idx], self.spec[idx], self.exponent[idx])

    @classmethod
    def zeros(cls, n: int) -> "Lobes":
        """Lobes of ``n`` diffuse points (no specular weight)."""
        w = np.zeros((n, 3), np.float32)
        w[:, 2] = 1.0
        return cls(w, np.zeros((n, 3), np.float32), np.zeros(n, np.float32))


def _check_lobes(lobes, n):
    if lobes is not None and (len(lobes) != n or lobes.exponent.shape != (n,)):
        raise ValueError(f"glossy lobes of {len(lobes)} points for a set of {n}")


@dataclass(frozen=True)
class Clamp:
    """How the geometry term G is bounded (the reference and every method share it).

    mode : ``"rmin"`` (the squared distance in 1/r^2 is at least ``value**2``; Mitsuba's
        VPL integrator), ``"gmax"`` (G <= ``value``; pbrt's igi) or ``"none"``.
    value : r_min in scene units, or g_max in 1/units^2.
    """

    mode: str = "rmin"
    value: float = 0.0

    def __post_init__(self):
        if self.mode not in ("rmin", "gmax", "none"):
            raise ValueError(f"clamp mode {self.mode!r} is not one of rmin, gmax, none")
        if self.mode != "none" and not (np.isfinite(self.value) and self.value > 0):
            raise ValueError(f"clamp value {self.value!r} for mode {self.mode!r} must be a positive number")

    @property
    def features(self) -> dict:
        """Kernel build flags for this bound (see cl/geometry.h)."""
        if self.mode == "rmin":
            return {"clamp_rmin": repr(float(np.float32(self.value) ** 2)) + "f"}
        if self.mode == "gmax":
            return {"clamp_gmax": repr(float(np.float32(self.value))) + "f"}
        return {}
