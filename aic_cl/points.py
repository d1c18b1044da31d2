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

__all__ = ["Receivers", "VPLs", "Clamp"]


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
    """

    position: np.ndarray
    normal: np.ndarray
    ray_origin: np.ndarray
    brdf: np.ndarray
    pixel: np.ndarray

    def __post_init__(self):
        for name in ("position", "normal", "ray_origin", "brdf"):
            object.__setattr__(self, name, _f32(getattr(self, name), (3,)))
        object.__setattr__(self, "pixel", np.ascontiguousarray(self.pixel, dtype=np.int64))

    def __len__(self) -> int:
        return int(self.position.shape[0])

    def __repr__(self) -> str:
        return f"Receivers(n={len(self)})"

    def take(self, idx) -> "Receivers":
        """The subset ``idx`` (a slice, index array or mask)."""
        return Receivers(self.position[idx], self.normal[idx], self.ray_origin[idx], self.brdf[idx], self.pixel[idx])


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
    """

    position: np.ndarray
    normal: np.ndarray
    ray_target: np.ndarray
    weight: np.ndarray
    omni: np.ndarray
    depth: np.ndarray
    paths: int = 0

    def __post_init__(self):
        for name in ("position", "normal", "ray_target", "weight"):
            object.__setattr__(self, name, _f32(getattr(self, name), (3,)))
        object.__setattr__(self, "omni", np.ascontiguousarray(self.omni, dtype=bool))
        object.__setattr__(self, "depth", np.ascontiguousarray(self.depth, dtype=np.int8))

    def __len__(self) -> int:
        return int(self.position.shape[0])

    def __repr__(self) -> str:
        return f"VPLs(n={len(self)}, paths={self.paths}, max_depth={int(self.depth.max(initial=0))})"

    def take(self, idx) -> "VPLs":
        return VPLs(self.position[idx], self.normal[idx], self.ray_target[idx], self.weight[idx],
                    self.omni[idx], self.depth[idx], self.paths)

    @property
    def has_omni(self) -> bool:
        return bool(self.omni.any())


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
