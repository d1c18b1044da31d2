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

__all__ = ["Receivers", "VPLs", "Lobes", "Clamp", "LUMINANCE", "KIND_SURFACE", "KIND_OMNI", "KIND_SPOT",
           "KIND_DIRECTIONAL"]

#: luminance of linear RGB (Rec. 709 weights, as ``luminance`` in cl/geometry.h)
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


def _f32(a, shape_tail):
    a = np.ascontiguousarray(a, dtype=np.float32)
    if a.shape[1:] != shape_tail:
        raise ValueError(f"expected shape (n, {', '.join(map(str, shape_tail))}), got {a.shape}")
    return a


def _nbytes(*arrays) -> int:
    return sum(int(a.nbytes) for a in arrays if a is not None)


@dataclass(frozen=True, repr=False)
class Receivers:
    """Shading points.

    position, normal, ray_origin : (n, 3) float32
    brdf : (n, 3) float32, the diffuse BRDF value albedo / pi (1/sr); zero where the
        surface is black from this side (one-sided material seen from the back).
    pixel : (n,) int64, flat pixel index (row-major) the point shades.
    glossy : :class:`Lobes` of the receivers (``w`` = unit direction to the viewer), or
        None when the scene has no glossy material.  The BRDF towards a direction ``wi`` is
        then ``brdf * T(normal . wi) + spec * lobe(w, wi)`` (:mod:`aic_cl.bsdf`; ``brdf``
        holds the coating's transmittance towards the viewer).
    vpl_depth_max : (n,) int32, the deepest VPL (:attr:`VPLs.depth`) each receiver takes
        light from, or None: every VPL.  A shading point behind a specular camera chain of k
        segments at a bounded ``max_depth`` D takes VPLs of depth <= D - k - 1 (the path
        camera - k segments - receiver - VPL - ... is then at most D segments long); the
        kernels apply it only in builds with the ``depth_limit`` feature.
    """

    position: np.ndarray
    normal: np.ndarray
    ray_origin: np.ndarray
    brdf: np.ndarray
    pixel: np.ndarray
    glossy: "Lobes | None" = None
    vpl_depth_max: np.ndarray | None = None

    def __post_init__(self):
        for name in ("position", "normal", "ray_origin", "brdf"):
            object.__setattr__(self, name, _f32(getattr(self, name), (3,)))
        object.__setattr__(self, "pixel", np.ascontiguousarray(self.pixel, dtype=np.int64))
        _check_lobes(self.glossy, len(self))
        if self.vpl_depth_max is not None:
            lim = np.ascontiguousarray(self.vpl_depth_max, dtype=np.int32).reshape(-1)
            if lim.shape != (len(self),):
                raise ValueError(f"VPL depth limits of {lim.shape[0]} points for a set of {len(self)}")
            object.__setattr__(self, "vpl_depth_max", lim)

    def __len__(self) -> int:
        return int(self.position.shape[0])

    def __repr__(self) -> str:
        return f"Receivers(n={len(self)})"

    @property
    def nbytes(self) -> int:
        """Bytes of the per-point arrays (what a stage that writes or reads them moves)."""
        return _nbytes(self.position, self.normal, self.ray_origin, self.brdf, self.pixel, self.glossy,
                       self.vpl_depth_max)

    def take(self, idx) -> "Receivers":
        """The subset ``idx`` (a slice, index array or mask)."""
        return Receivers(self.position[idx], self.normal[idx], self.ray_origin[idx], self.brdf[idx], self.pixel[idx],
                         None if self.glossy is None else self.glossy.take(idx),
                         None if self.vpl_depth_max is None else self.vpl_depth_max[idx])


#: VPL kinds as the kernels see them (``vomni`` byte; cl/geometry.h AIC_VPL_*)
KIND_SURFACE, KIND_OMNI, KIND_SPOT, KIND_DIRECTIONAL = 0, 1, 2, 3


@dataclass(frozen=True, repr=False)
class VPLs:
    """Virtual point lights.

    position, normal, ray_target : (n, 3) float32
    weight : (n, 3) float32, W: the radiant intensity per unit cosine the VPL sends,
        i.e. path flux times the BRDF at the VPL (rho / pi for a diffuse bounce, 1 / pi
        for a point on a diffuse emitter) divided by the number of light paths.  The
        contribution at a receiver is ``W * G * f_receiver * V``.
    omni : (n,) bool, True for point-light and spot-light VPLs (no cosine at the VPL;
        ``normal`` unused by point lights, the spot's axis for spot lights).
    depth : (n,) int8, 0 for emission VPLs, k for the k-th bounce.
    spot : (n, 4) float32, for spot-light VPLs ``(cos cutoff, cos beam, cutoff, 1 / (cutoff - beam))``
        (radians; 0 for a hard edge), zeros for every other VPL: ``G`` gets the spot's falloff
        (see :class:`aic_cl.scene.SpotLight`).
    directional : (n,) bool, VPLs at infinity (directional and environment lights):
        ``normal`` is the unit direction *towards* the light, ``G = max(0, n_x . normal)``
        (no distance, no bound) and shadow rays run ``far`` along ``normal`` from the receiver.
    radius : radius of the scene's bounding sphere (directional VPLs' power is W pi radius^2).
    glossy : :class:`Lobes` of the VPLs, or None when the scene has no glossy material.
        ``w`` is the unit direction the light path arrived from (towards its previous
        vertex) and ``spec`` the path flux times the specular colour per path count,
        *without* the lobe, which the kernels evaluate towards each receiver: the VPL sends
        ``weight * T(normal . wo) + spec * lobe(w, wo)`` towards ``wo`` (:mod:`aic_cl.bsdf`).
        Diffuse VPLs have material row -1, so their ``weight`` keeps its meaning.
        Emission VPLs (area-light points, point, spot, directional and environment lights)
        are never glossy.
    """

    position: np.ndarray
    normal: np.ndarray
    ray_target: np.ndarray
    weight: np.ndarray
    omni: np.ndarray
    depth: np.ndarray
    paths: int = 0
    spot: np.ndarray | None = None
    directional: np.ndarray | None = None
    radius: float = 0.0
    glossy: "Lobes | None" = None

    def __post_init__(self):
        for name in ("position", "normal", "ray_target", "weight"):
            object.__setattr__(self, name, _f32(getattr(self, name), (3,)))
        n = self.position.shape[0]
        object.__setattr__(self, "omni", np.ascontiguousarray(self.omni, dtype=bool))
        object.__setattr__(self, "depth", np.ascontiguousarray(self.depth, dtype=np.int8))
        object.__setattr__(self, "spot", np.zeros((n, 4), np.float32) if self.spot is None
                           else _f32(self.spot, (4,)))
        object.__setattr__(self, "directional", np.zeros(n, bool) if self.directional is None
                           else np.ascontiguousarray(self.directional, dtype=bool))
        _check_lobes(self.glossy, len(self))

    def __len__(self) -> int:
        return int(self.position.shape[0])

    def __repr__(self) -> str:
        return f"VPLs(n={len(self)}, paths={self.paths}, max_depth={int(self.depth.max(initial=0))})"

    @property
    def nbytes(self) -> int:
        """Bytes of the per-VPL arrays."""
        return _nbytes(self.position, self.normal, self.ray_target, self.weight, self.omni, self.depth, self.spot,
                       self.directional, self.glossy)

    def take(self, idx) -> "VPLs":
        return VPLs(self.position[idx], self.normal[idx], self.ray_target[idx], self.weight[idx],
                    self.omni[idx], self.depth[idx], self.paths, self.spot[idx], self.directional[idx], self.radius,
                    None if self.glossy is None else self.glossy.take(idx))

    @property
    def has_omni(self) -> bool:
        return bool(self.omni.any())

    @property
    def is_spot(self) -> np.ndarray:
        return self.spot[:, 2] > 0

    @property
    def has_spot(self) -> bool:
        return bool(self.is_spot.any())

    @property
    def has_directional(self) -> bool:
        return bool(self.directional.any())

    @property
    def kind(self) -> np.ndarray:
        """(n,) uint8: KIND_SURFACE, KIND_OMNI, KIND_SPOT or KIND_DIRECTIONAL."""
        k = np.where(self.omni, KIND_OMNI, KIND_SURFACE)
        k = np.where(self.omni & self.is_spot, KIND_SPOT, k)
        return np.where(self.directional, KIND_DIRECTIONAL, k).astype(np.uint8)

    @property
    def power_scale(self) -> np.ndarray:
        """(n,) float64: a VPL's power over ``pi Y(W)`` (a surface VPL's): 4 for a point light,
        the profile's solid angle / pi for a spot, radius^2 for a VPL at infinity."""
        c, b = self.spot[:, 2].astype(np.float64), np.arccos(np.clip(self.spot[:, 1], -1, 1)).astype(np.float64)
        width = c - b
        spot = 2 * np.where(width > 1e-6, 1 - (np.sin(c) - np.sin(b)) / np.where(width > 1e-6, width, 1.0),
                            1 - np.cos(c))
        out = np.where(self.omni, np.where(self.is_spot, spot, 4.0), 1.0)
        return np.where(self.directional, float(self.radius) ** 2, out)

    @property
    def far(self) -> float:
        """Length of a directional VPL's shadow ray: from any receiver it leaves the bounding sphere."""
        return 3.0 * float(self.radius)

    def power(self) -> np.ndarray:
        """(n,) float64, proportional to the power each VPL sends: Y(W) * :attr:`power_scale`
        (x4 for point lights, which spread it over 4 pi rather than pi; the profile's solid
        angle / pi for spots; radius^2 for VPLs at infinity), plus Y(S) / pi for a glossy
        lobe (a lobe sends at most S, a diffuse VPL pi W)."""
        y = self.weight.astype(np.float64) @ LUMINANCE
        p = y * self.power_scale
        if self.glossy is not None:
            p = p + (self.glossy.spec.astype(np.float64) @ LUMINANCE) / np.pi
        return p


@dataclass(frozen=True, repr=False)
class Lobes:
    """The BSDF lobes of a point set (receivers or VPLs), see :mod:`aic_cl.bsdf` and docs/DESIGN.md.

    w : (n, 3) float32 the point's own unit direction (receivers: towards the viewer;
        VPLs: towards the light's previous vertex)
    spec : (n, 3) float32 lobe weight (receivers: the specular colour; VPLs: path flux x it /
        paths); 0 for diffuse points
    material : (n,) int32 row of ``table`` (-1: diffuse, no lobe and no coating)
    table : (M, :data:`aic_cl.bsdf.ROW`) float32 the scene's material table
    tangent : (n, 3) float32 unit tangents, the shading frame's ``s`` (orthogonal to the
        point's normal) where the table has an anisotropic row, else None
    """

    w: np.ndarray
    spec: np.ndarray
    material: np.ndarray
    table: np.ndarray = None
    tangent: np.ndarray | None = None

    def __post_init__(self):
        from .bsdf import ROW
        object.__setattr__(self, "w", _f32(self.w, (3,)))
        object.__setattr__(self, "spec", _f32(self.spec, (3,)))
        object.__setattr__(self, "material", np.ascontiguousarray(self.material, dtype=np.int32).reshape(-1))
        table = np.zeros((1, ROW), np.float32) if self.table is None else self.table
        table = np.ascontiguousarray(table, dtype=np.float32).reshape(-1, ROW)
        object.__setattr__(self, "table", table)
        if self.tangent is not None:
            object.__setattr__(self, "tangent", _f32(self.tangent, (3,)))
            if len(self.tangent) != len(self.w):
                raise ValueError(f"{len(self.tangent)} tangents for {len(self.w)} lobes")
        if self.material.size and self.material.max() >= len(table):
            raise ValueError(f"material rows up to {int(self.material.max())} for a table of {len(table)}")

    def __len__(self) -> int:
        return int(self.w.shape[0])

    def __repr__(self) -> str:
        return f"Lobes(n={len(self)}, glossy={int(self.spec.any(axis=1).sum())}, materials={len(self.table)})"

    @property
    def nbytes(self) -> int:
        """Bytes of the per-point arrays (the shared table left out)."""
        return _nbytes(self.w, self.spec, self.material) + (0 if self.tangent is None else _nbytes(self.tangent))

    def take(self, idx) -> "Lobes":
        return Lobes(self.w[idx], self.spec[idx], self.material[idx], self.table,
                     None if self.tangent is None else self.tangent[idx])

    @classmethod
    def zeros(cls, n: int) -> "Lobes":
        """Lobes of ``n`` diffuse points (no specular weight, no material row)."""
        w = np.zeros((n, 3), np.float32)
        w[:, 2] = 1.0
        return cls(w, np.zeros((n, 3), np.float32), np.full(n, -1, np.int32))


def _check_lobes(lobes, n):
    if lobes is not None and (len(lobes) != n or lobes.material.shape != (n,)):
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
