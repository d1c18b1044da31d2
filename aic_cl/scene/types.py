"""Scene data: flat numpy arrays plus a few small frozen dataclasses.

Everything the renderer needs from a scene file ends up here, in world space and
linear RGB, so no other part of the library ever reads a scene file.

Geometry is one triangle soup for the whole scene:

* ``positions``  (V, 3) float32, world space.
* ``normals``    (V, 3) float32, unit shading normals per vertex.  Shapes shaded flat
  (cubes, rectangles, ``face_normals``) do not share vertices between faces, so a
  per-vertex normal is always well defined.
* ``uvs``        (V, 2) float32 texture coordinates (zeros where a shape has none).
* ``triangles``  (T, 3) int32 vertex indices.
* ``tri_material`` (T,) int32 index into ``materials``.
* ``tri_emission`` (T, 3) float32 emitted radiance of area lights (zero elsewhere);
  area lights emit on the front side (the side the geometric normal
  ``(p1 - p0) x (p2 - p0)`` points to) only, as in Mitsuba.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Texture", "Material", "PointLight", "Camera", "Scene", "MAX_PHONG_EXPONENT"]


def _array_repr(a) -> str:
    if a is None:
        return "None"
    return f"array{tuple(a.shape)}:{a.dtype}"


@dataclass(frozen=True, repr=False)
class Texture:
    """A bitmap in linear RGB.

    ``image`` is (H, W, 3) float32, row 0 at the top of the picture; ``uv`` (0, 0) is
    the bottom-left corner (Mitsuba's convention: ``v`` is flipped on lookup).
    """

    image: np.ndarray
    filename: str = ""
    filter: str = "bilinear"  # or "nearest"

    def __repr__(self) -> str:
        return f"Texture({self.filename!r}, {_array_repr(self.image)}, filter={self.filter!r})"

    def lookup(self, uv: np.ndarray) -> np.ndarray:
        """Linear RGB at texture coordinates ``uv`` (n, 2), wrapping (repeat). Returns (n, 3) float32."""
        img = self.image
        h, w = img.shape[:2]
        u = np.asarray(uv[:, 0], dtype=np.float64)
        v = 1.0 - np.asarray(uv[:, 1], dtype=np.float64)
        x = u * w - 0.5
        y = v * h - 0.5
        if self.filter == "nearest":
            xi = np.floor(x + 0.5).astype(np.int64) % w
            yi = np.floor(y + 0.5).astype(np.int64) % h
            return img[yi, xi].astype(np.float32)
        x0 = np.floor(x)
        y0 = np.floor(y)
        fx = (x - x0)[:, None]
        fy = (y - y0)[:, None]
        x0 = x0.astype(np.int64)
        y0 = y0.astype(np.int64)
        xa, xb = x0 % w, (x0 + 1) % w
        ya, yb = y0 % h, (y0 + 1) % h
        top = img[ya, xa] * (1 - fx) + img[ya, xb] * fx
        bot = img[yb, xa] * (1 - fx) + img[yb, xb] * fx
        return (top * (1 - fy) + bot * fy).astype(np.float32)


#: largest Phong exponent kept (sharper lobes are clamped to it; see docs/DESIGN.md)
MAX_PHONG_EXPONENT = 1000.0


@dataclass(frozen=True, repr=False)
class Material:
    """A BSDF of the project's material model (docs/DESIGN.md, "Materials").

    ``kind`` is ``"diffuse"`` (Lambertian ``reflectance`` / pi) or ``"phong"``: the
    diffuse part plus an energy-conserving normalised Phong lobe

        f(wi, wo) = kd / pi + ks (n + 2) / (2 pi) max(0, cos alpha)^n,

    alpha the angle between wi and the mirror direction of wo about the shading normal,
    ``kd`` = ``reflectance`` (3,) (or a ``texture``), ``ks`` = ``specular`` (3,), ``n`` =
    ``exponent``.  ``kd + ks`` is at most 1 per channel (the loader scales ``ks`` down).
    ``twosided`` False means the back side (against the geometric normal) is black,
    as Mitsuba's one-sided BSDFs.
    """

    name: str
    reflectance: np.ndarray = field(default_factory=lambda: np.full(3, 0.5, np.float32))
    texture: Texture | None = None
    twosided: bool = False
    kind: str = "diffuse"
    specular: np.ndarray = field(default_factory=lambda: np.zeros(3, np.float32))
    exponent: float = 0.0

    def __post_init__(self):
        r = np.asarray(self.reflectance, dtype=np.float32).reshape(3)
        object.__setattr__(self, "reflectance", r)
        ks = np.asarray(self.specular, dtype=np.float32).reshape(3)
        object.__setattr__(self, "specular", ks)
        object.__setattr__(self, "exponent", float(self.exponent))
        if self.kind not in ("diffuse", "phong"):
            raise ValueError(f"material {self.name!r}: unsupported kind {self.kind!r} (diffuse, phong)")
        if self.kind == "diffuse" and (ks.any() or self.exponent):
            raise ValueError(f"material {self.name!r}: a diffuse material has no specular lobe")
        if self.kind == "phong" and not (np.all(ks >= 0) and 0 <= self.exponent <= MAX_PHONG_EXPONENT):
            raise ValueError(f"material {self.name!r}: specular {ks.tolist()} must be >= 0 and exponent "
                             f"{self.exponent} in [0, {MAX_PHONG_EXPONENT}]")

    @property
    def glossy(self) -> bool:
        """True when the material has a specular lobe with some weight."""
        return self.kind == "phong" and bool(self.specular.any())

    def __repr__(self) -> str:
        refl = self.texture if self.texture is not None else np.round(self.reflectance, 4).tolist()
        extra = (f", specular={np.round(self.specular, 4).tolist()}, exponent={self.exponent:g}"
                 if self.kind == "phong" else "")
        return f"Material({self.name!r}, {self.kind}, reflectance={refl}{extra}, twosided={self.twosided})"


@dataclass(frozen=True, repr=False)
class PointLight:
    """An isotropic point light: ``intensity`` (3,) in W/sr (linear RGB) at ``position`` (3,)."""

    position: np.ndarray
    intensity: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "position", np.asarray(self.position, np.float64).reshape(3))
        object.__setattr__(self, "intensity", np.asarray(self.intensity, np.float64).reshape(3))

    def __repr__(self) -> str:
        return f"PointLight(position={self.position.tolist()}, intensity={self.intensity.tolist()})"


@dataclass(frozen=True, repr=False)
class Camera:
    """A pinhole camera in Mitsuba's convention.

    ``to_world`` (4, 4) float64 maps camera space to world space; the camera looks
    along its local +z, local +y is up and local +x points to the *left* of the
    image.  ``fov_x`` is the full horizontal field of view in degrees (the loader
    converts ``fov_axis`` y / diagonal / smaller / larger to it).
    """

    to_world: np.ndarray
    fov_x: float
    width: int
    height: int
    near: float = 1e-2
    far: float = 1e4

    def __post_init__(self):
        object.__setattr__(self, "to_world", np.asarray(self.to_world, np.float64).reshape(4, 4))
        if not (0.0 < self.fov_x < 180.0):
            raise ValueError(f"camera fov {self.fov_x} must lie in (0, 180) degrees")
        if self.width < 1 or self.height < 1:
            raise ValueError(f"film size {self.width}x{self.height} must be positive")

    def __repr__(self) -> str:
        o = self.origin.round(4).tolist()
        return f"Camera(origin={o}, fov_x={self.fov_x:.4g}, {self.width}x{self.height})"

    @property
    def origin(self) -> np.ndarray:
        return self.to_world[:3, 3].copy()

    def with_resolution(self, width: int, height: int) -> "Camera":
        """The same camera with another film size; the horizontal field of view is kept."""
        return dataclasses.replace(self, width=int(width), height=int(height))

    def ray_directions(self, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        """Unit world-space directions (n, 3) float64 through film positions ``px, py``
        in pixels (0, 0 = top-left corner of the image; pixel centres at +0.5)."""
        tx = math.tan(math.radians(self.fov_x) * 0.5)
        ty = tx * self.height / self.width
        sx = np.asarray(px, np.float64) / self.width
        sy = np.asarray(py, np.float64) / self.height
        d_local = np.stack([(1.0 - 2.0 * sx) * tx, (1.0 - 2.0 * sy) * ty, np.ones_like(sx)], axis=-1)
        d = d_local @ self.to_world[:3, :3].T
        return d / np.linalg.norm(d, axis=-1, keepdims=True)


@dataclass(frozen=True, repr=False)
class Scene:
    """A loaded scene.  See the module docstring for the array layout."""

    positions: np.ndarray
    normals: np.ndarray
    uvs: np.ndarray
    triangles: np.ndarray
    tri_material: np.ndarray
    tri_emission: np.ndarray
    materials: tuple[Material, ...]
    point_lights: tuple[PointLight, ...]
    camera: Camera
    max_depth: int = -1  # Mitsuba's: -1 = unbounded; 2 = direct light only
    name: str = "scene"
    path: str = ""
    params: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    def __repr__(self) -> str:
        return (
            f"Scene({self.name!r}, triangles={self.triangle_count}, materials={len(self.materials)}, "
            f"emissive_triangles={int(self.emissive_mask.sum())}, point_lights={len(self.point_lights)}, "
            f"max_depth={self.max_depth}, {self.camera!r})"
        )

    @property
    def triangle_count(self) -> int:
        return int(self.triangles.shape[0])

    @property
    def emissive_mask(self) -> np.ndarray:
        """(T,) bool: triangles of area lights."""
        return np.any(self.tri_emission > 0, axis=1)

    @property
    def bbox(self) -> tuple[np.ndarray, np.ndarray]:
        """World bounding box (lo, hi) of the geometry and point lights, float64."""
        pts = [self.positions.astype(np.float64)]
        if self.point_lights:
            pts.append(np.stack([pl.position for pl in self.point_lights]))
        p = np.concatenate(pts)
        return p.min(axis=0), p.max(axis=0)

    @property
    def extent(self) -> float:
        """Length of the bounding-box diagonal: the scene's length scale."""
        lo, hi = self.bbox
        return float(np.linalg.norm(hi - lo))

    def replace(self, **changes) -> "Scene":
        return dataclasses.replace(self, **changes)
