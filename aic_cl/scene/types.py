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
import functools
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Texture", "Material", "PointLight", "SpotLight", "DirectionalLight", "EnvironmentLight", "Camera", "Scene",
           "MAX_PHONG_EXPONENT", "MATERIAL_KINDS"]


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
        # texels by flat index: one take per corner is several times faster than 2-D
        # fancy indexing, and reads the same texels
        texels = img.reshape(h * w, img.shape[2])
        if self.filter == "nearest":
            xi = np.floor(x + 0.5).astype(np.int64) % w
            yi = np.floor(y + 0.5).astype(np.int64) % h
            return texels.take(yi * w + xi, axis=0).astype(np.float32)
        x0 = np.floor(x)
        y0 = np.floor(y)
        fx = (x - x0)[:, None]
        fy = (y - y0)[:, None]
        x0 = x0.astype(np.int64)
        y0 = y0.astype(np.int64)
        xa, xb = x0 % w, (x0 + 1) % w
        ya, yb = (y0 % h) * w, ((y0 + 1) % h) * w
        top = texels.take(ya + xa, axis=0) * (1 - fx) + texels.take(ya + xb, axis=0) * fx
        bot = texels.take(yb + xa, axis=0) * (1 - fx) + texels.take(yb + xb, axis=0) * fx
        return (top * (1 - fy) + bot * fy).astype(np.float32)


#: largest Phong exponent kept (sharper lobes are clamped to it; see docs/DESIGN.md)
MAX_PHONG_EXPONENT = 1000.0


#: material kinds (docs/DESIGN.md, "Materials"; the models in :mod:`aic_cl.bsdf`)
MATERIAL_KINDS = ("diffuse", "phong", "plastic", "roughplastic", "conductor", "roughconductor", "dielectric",
                  "thindielectric")


@dataclass(frozen=True, repr=False)
class Material:
    """A BSDF of the project's material model (docs/DESIGN.md, "Materials"; :mod:`aic_cl.bsdf`).

    ``kind`` is one of :data:`MATERIAL_KINDS`:

    * ``"diffuse"``: Lambertian ``reflectance`` / pi (or a ``texture``);
    * ``"phong"``: the diffuse part plus an energy-conserving normalised Phong lobe
      ``ks (n + 2) / (2 pi) max(0, cos alpha)^n``, ``ks`` = ``specular`` (3,), ``n`` =
      ``exponent``, ``kd + ks`` at most 1 per channel (the loader scales ``ks`` down);
    * ``"plastic"`` / ``"roughplastic"``: Mitsuba 3's coated diffuse base of colour
      ``reflectance`` under a dielectric interface of relative ior ``eta`` (``nonlinear``),
      with a delta (plastic) or microfacet (roughplastic: ``distribution``, ``alpha``)
      reflection of colour ``specular``;
    * ``"conductor"`` / ``"roughconductor"``: a delta or microfacet reflection with the
      conductor Fresnel of the complex ior ``cond_eta + i cond_k`` (3,) times ``specular``;
      a roughconductor with ``alpha_v`` is anisotropic: ``alpha`` along the shading frame's
      ``s`` (the mesh's dp/du), ``alpha_v`` along ``t``;
    * ``"dielectric"`` / ``"thindielectric"``: Mitsuba's smooth glass of relative ior ``eta``
      (interior over exterior): delta reflection (``specular``) and refraction
      (``transmittance``), Fresnel-weighted; the thin sheet transmits straight through.
      No VPL gather sees them; light paths reflect or pass (:mod:`aic_cl.vpl`).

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
    alpha: float = 0.1
    #: roughconductor's alpha along the shading frame's t (``alpha`` is then alpha_u, along s);
    #: None: isotropic
    alpha_v: float | None = None
    distribution: str = "beckmann"
    eta: float = 1.49 / 1.000277
    nonlinear: bool = False
    cond_eta: np.ndarray = field(default_factory=lambda: np.zeros(3))
    cond_k: np.ndarray = field(default_factory=lambda: np.ones(3))
    transmittance: np.ndarray = field(default_factory=lambda: np.ones(3))
    # What the surface adds beyond its BRDF (aic_cl/scene/surface_ops.py), None where absent:
    # a cut-out mask, a bump or normal map, a delta BSDF the camera chain follows
    mask: "Opacity | None" = None
    normals: "NormalPerturbation | None" = None
    delta_bsdf: "DeltaBsdf | None" = None

    def __post_init__(self):
        r = np.asarray(self.reflectance, dtype=np.float32).reshape(3)
        object.__setattr__(self, "reflectance", r)
        ks = np.asarray(self.specular, dtype=np.float32).reshape(3)
        object.__setattr__(self, "specular", ks)
        object.__setattr__(self, "exponent", float(self.exponent))
        object.__setattr__(self, "alpha", float(self.alpha))
        if self.alpha_v is not None:
            object.__setattr__(self, "alpha_v", float(self.alpha_v))
        object.__setattr__(self, "eta", float(self.eta))
        object.__setattr__(self, "cond_eta", np.asarray(self.cond_eta, np.float64).reshape(3))
        object.__setattr__(self, "cond_k", np.asarray(self.cond_k, np.float64).reshape(3))
        object.__setattr__(self, "transmittance", np.asarray(self.transmittance, np.float64).reshape(3))
        if self.kind not in MATERIAL_KINDS:
            raise ValueError(f"material {self.name!r}: unsupported kind {self.kind!r} ({', '.join(MATERIAL_KINDS)})")
        if self.kind == "diffuse" and (ks.any() or self.exponent):
            raise ValueError(f"material {self.name!r}: a diffuse material has no specular lobe")
        if self.kind == "phong" and not (np.all(ks >= 0) and 0 <= self.exponent <= MAX_PHONG_EXPONENT):
            raise ValueError(f"material {self.name!r}: specular {ks.tolist()} must be >= 0 and exponent "
                             f"{self.exponent} in [0, {MAX_PHONG_EXPONENT}]")
        if self.kind.startswith("rough") and not (self.alpha > 0 and np.isfinite(self.alpha)):
            raise ValueError(f"material {self.name!r}: roughness alpha {self.alpha} must be positive")
        if self.alpha_v is not None and not (self.kind == "roughconductor" and self.alpha_v > 0
                                             and np.isfinite(self.alpha_v)):
            raise ValueError(f"material {self.name!r}: alpha_v {self.alpha_v} needs a roughconductor and a "
                             "positive value")
        if self.distribution not in ("beckmann", "ggx"):
            raise ValueError(f"material {self.name!r}: distribution {self.distribution!r} (beckmann, ggx)")
        if self.kind.endswith("plastic") and not (self.eta > 0 and self.eta != 1):
            raise ValueError(f"material {self.name!r}: the coating's relative ior {self.eta} must be positive "
                             "and not 1")
        if self.kind.endswith("dielectric") and not (self.eta > 0 and np.isfinite(self.eta)):
            raise ValueError(f"material {self.name!r}: the relative ior {self.eta} must be positive")

    @property
    def glossy(self) -> bool:
        """True when the material is more than diffuse: a lobe with some weight (phong), a
        coating or a conductor (its row of the material table, :func:`aic_cl.bsdf.material_table`)."""
        if self.kind == "phong":
            return bool(self.specular.any())
        return self.kind != "diffuse"

    @property
    def delta(self) -> bool:
        """True for the kinds with a delta lobe (plastic's coat, the smooth conductor, glass)."""
        return self.kind in ("plastic", "conductor", "dielectric", "thindielectric")

    def __repr__(self) -> str:
        refl = self.texture if self.texture is not None else np.round(self.reflectance, 4).tolist()
        extra = ""
        if self.kind == "phong":
            extra = f", specular={np.round(self.specular, 4).tolist()}, exponent={self.exponent:g}"
        elif self.kind != "diffuse":
            extra = f", specular={np.round(self.specular, 4).tolist()}"
            if self.kind.startswith("rough"):
                extra += f", {self.distribution} alpha={self.alpha:g}"
                if self.alpha_v is not None:
                    extra += f" alpha_v={self.alpha_v:g}"
            if self.kind.endswith("plastic"):
                extra += f", eta={self.eta:.4g}" + (", nonlinear" if self.nonlinear else "")
            elif self.kind.endswith("dielectric"):
                extra += f", transmittance={np.round(self.transmittance, 4).tolist()}, eta={self.eta:.4g}"
            else:
                extra += f", eta={np.round(self.cond_eta, 4).tolist()}, k={np.round(self.cond_k, 4).tolist()}"
        ops = "".join(f", {k}={getattr(self, k)!r}" for k in ("mask", "normals", "delta_bsdf") if getattr(self, k) is not None)
        return f"Material({self.name!r}, {self.kind}, reflectance={refl}{extra}, twosided={self.twosided}{ops})"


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


def _unit3(v, what: str) -> np.ndarray:
    v = np.asarray(v, np.float64).reshape(3)
    n = float(np.linalg.norm(v))
    if not (n > 0) or not np.isfinite(n):
        raise ValueError(f"{what} {v.tolist()} is not a direction")
    return v / n


@dataclass(frozen=True, repr=False)
class SpotLight:
    """Mitsuba's ``spot``: a point light at ``position`` (3,) shining along unit ``axis`` (3,).

    Radiant intensity ``intensity * falloff(theta)`` (W/sr) at angle theta from the axis:
    1 inside ``beam`` (radians), ``(cutoff - theta) / (cutoff - beam)`` between ``beam`` and
    ``cutoff``, 0 beyond ``cutoff`` (Mitsuba 3's ``falloff_curve``).
    """

    position: np.ndarray
    axis: np.ndarray
    intensity: np.ndarray
    cutoff: float = math.radians(20.0)
    beam: float = math.radians(15.0)

    def __post_init__(self):
        object.__setattr__(self, "position", np.asarray(self.position, np.float64).reshape(3))
        object.__setattr__(self, "axis", _unit3(self.axis, "spot axis"))
        object.__setattr__(self, "intensity", np.asarray(self.intensity, np.float64).reshape(3))
        if not (0.0 < self.cutoff <= math.pi):
            raise ValueError(f"spot cutoff {self.cutoff} must lie in (0, pi]")
        object.__setattr__(self, "beam", float(min(max(self.beam, 0.0), self.cutoff)))

    def __repr__(self) -> str:
        return (f"SpotLight(position={self.position.tolist()}, axis={np.round(self.axis, 4).tolist()}, "
                f"intensity={self.intensity.tolist()}, cutoff={math.degrees(self.cutoff):.4g} deg, "
                f"beam={math.degrees(self.beam):.4g} deg)")

    def falloff(self, cos_theta: np.ndarray) -> np.ndarray:
        """The profile at ``cos_theta`` (any shape), float64 in [0, 1]."""
        c = np.clip(np.asarray(cos_theta, np.float64), -1.0, 1.0)
        width = self.cutoff - self.beam
        ramp = (self.cutoff - np.arccos(c)) / width if width > 0 else np.ones_like(c)
        return np.where(c > math.cos(self.cutoff), np.where(c >= math.cos(self.beam), 1.0, ramp), 0.0)

    @property
    def solid_angle(self) -> float:
        """Integral of the profile over the sphere (sr): the power is ``solid_angle * intensity``.

        ``2 pi (1 - (sin c - sin b) / (c - b))`` for cutoff c > beam b (the ramp integrated
        in closed form), ``2 pi (1 - cos c)`` for c = b.
        """
        c, b = self.cutoff, self.beam
        if c - b <= 1e-6:
            return 2 * math.pi * (1 - math.cos(c))
        return 2 * math.pi * (1 - (math.sin(c) - math.sin(b)) / (c - b))


@dataclass(frozen=True, repr=False)
class DirectionalLight:
    """Mitsuba's ``directional``: light at infinity travelling along unit ``direction`` (3,),
    ``irradiance`` (3,) W/m^2 on a surface facing it."""

    direction: np.ndarray
    irradiance: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "direction", _unit3(self.direction, "directional light direction"))
        object.__setattr__(self, "irradiance", np.asarray(self.irradiance, np.float64).reshape(3))

    def __repr__(self) -> str:
        return (f"DirectionalLight(direction={np.round(self.direction, 4).tolist()}, "
                f"irradiance={self.irradiance.tolist()})")


@dataclass(frozen=True, repr=False)
class EnvironmentLight:
    """Light from infinitely far away in every direction: Mitsuba's ``envmap`` or ``constant``.

    ``image`` (H, W, 3) float32 linear RGB radiance, already times ``scale``; ``None`` for
    the ``constant`` emitter, whose radiance is ``radiance`` (3,) in every direction.
    ``to_world`` (4, 4) maps the map's frame to the world (rotation part used).

    Lat-long mapping (Mitsuba 3's ``envmap``): a world direction w *towards* the light is
    taken to the map's frame, ``v = to_world^-1 w``, then
    ``u = atan2(v.x, -v.z) / (2 pi)`` (wrapped to [0, 1)) and ``t = acos(v.y) / pi``:
    +y is the top row.  Radiance is bilinear in the texel grid whose columns sit at
    ``x = u W - 1/2`` (wrapping) and whose rows sit at ``y = t (H - 1)`` (row 0 exactly at
    the pole +y, row H-1 at -y), as Mitsuba 3's ``envmap`` evaluates it.
    """

    image: np.ndarray | None = None
    radiance: np.ndarray | None = None
    to_world: np.ndarray = field(default_factory=lambda: np.eye(4))
    filename: str = ""

    def __post_init__(self):
        object.__setattr__(self, "to_world", np.asarray(self.to_world, np.float64).reshape(4, 4))
        if self.image is None:
            if self.radiance is None:
                raise ValueError("an environment light needs an image or a radiance")
            object.__setattr__(self, "radiance", np.asarray(self.radiance, np.float64).reshape(3))
        else:
            img = np.ascontiguousarray(self.image, np.float32)
            if img.ndim != 3 or img.shape[2] != 3 or img.shape[0] < 2 or img.shape[1] < 2:
                raise ValueError(f"environment map of shape {img.shape}: need (H >= 2, W >= 2, 3)")
            object.__setattr__(self, "image", img)
        rot = self.to_world[:3, :3]
        object.__setattr__(self, "_to_local", np.linalg.inv(rot))

    def __repr__(self) -> str:
        if self.image is None:
            return f"EnvironmentLight(constant radiance={self.radiance.tolist()})"
        return f"EnvironmentLight({self.filename!r}, {_array_repr(self.image)})"

    @property
    def constant(self) -> bool:
        return self.image is None

    def to_local(self, w: np.ndarray) -> np.ndarray:
        """World directions (n, 3) in the map's frame, unit length."""
        v = np.asarray(w, np.float64) @ self._to_local.T
        return v / np.linalg.norm(v, axis=-1, keepdims=True)

    def to_world_dirs(self, v: np.ndarray) -> np.ndarray:
        """Map-frame directions (n, 3) in world space, unit length."""
        w = np.asarray(v, np.float64) @ self.to_world[:3, :3].T
        return w / np.linalg.norm(w, axis=-1, keepdims=True)

    def eval(self, w: np.ndarray) -> np.ndarray:
        """Radiance (n, 3) float64 arriving from world directions ``w`` (n, 3) (towards the light)."""
        w = np.asarray(w, np.float64).reshape(-1, 3)
        if self.image is None:
            return np.broadcast_to(self.radiance, w.shape).copy()
        v = self.to_local(w)
        u = np.mod(np.arctan2(v[:, 0], -v[:, 2]) / (2 * math.pi), 1.0)
        t = np.arccos(np.clip(v[:, 1], -1.0, 1.0)) / math.pi
        h, wd = self.image.shape[:2]
        x = u * wd - 0.5
        y = np.clip(t * (h - 1), 0.0, h - 1.0)
        x0 = np.floor(x)
        y0 = np.minimum(np.floor(y), h - 2)
        fx, fy = (x - x0)[:, None], (y - y0)[:, None]
        xa, xb = x0.astype(np.int64) % wd, (x0.astype(np.int64) + 1) % wd
        ya = y0.astype(np.int64)
        img = self.image  # float32 texels, gathered before widening to float64
        top = img[ya, xa].astype(np.float64) * (1 - fx) + img[ya, xb].astype(np.float64) * fx
        bot = img[ya + 1, xa].astype(np.float64) * (1 - fx) + img[ya + 1, xb].astype(np.float64) * fx
        return top * (1 - fy) + bot * fy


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
    #: the film's reconstruction filter (Mitsuba's ``rfilter``: box, tent, gaussian, its default)
    #: and its parameter (tent radius, gaussian stddev; None: Mitsuba's default)
    rfilter: str = "gaussian"
    rfilter_param: float | None = None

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
    #: the parameters the scene file defines or uses (its ``<default>`` s and ``$name`` s; for a
    #: bare mesh, the ones the loader reads): the names ``--set`` may give
    param_names: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    spot_lights: tuple[SpotLight, ...] = ()
    directional_lights: tuple[DirectionalLight, ...] = ()
    environment: EnvironmentLight | None = None

    def __repr__(self) -> str:
        return (
            f"Scene({self.name!r}, triangles={self.triangle_count}, materials={len(self.materials)}, "
            f"emissive_triangles={int(self.emissive_mask.sum())}, point_lights={len(self.point_lights)}, "
            f"spot_lights={len(self.spot_lights)}, directional_lights={len(self.directional_lights)}, "
            f"environment={self.environment is not None}, "
            f"max_depth={self.max_depth}, {self.camera!r})"
        )

    @property
    def triangle_count(self) -> int:
        return int(self.triangles.shape[0])

    @property
    def emissive_mask(self) -> np.ndarray:
        """(T,) bool: triangles of area lights."""
        return np.any(self.tri_emission > 0, axis=1)

    @functools.cached_property
    def bbox(self) -> tuple[np.ndarray, np.ndarray]:
        """World bounding box (lo, hi) of the geometry, point and spot lights, float64.

        Computed once per scene (a render asks for it about ten times; a scene is not
        changed in place, :meth:`replace` makes a new one), per coordinate on the
        positions as stored: min and max commute with the exact widening to float64."""
        pos = np.asarray(self.positions)
        if len(pos):
            cols = [np.ascontiguousarray(pos[:, k]) for k in range(3)]
            lo = np.array([c.min() for c in cols], np.float64)
            hi = np.array([c.max() for c in cols], np.float64)
        else:
            lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        pts = [np.stack([pl.position for pl in self.point_lights])] if self.point_lights else []
        if self.spot_lights:
            pts.append(np.stack([sl.position for sl in self.spot_lights]))
        if pts:
            p = np.concatenate(pts).astype(np.float64)
            lo, hi = np.minimum(lo, p.min(axis=0)), np.maximum(hi, p.max(axis=0))
        return lo, hi

    @property
    def extent(self) -> float:
        """Length of the bounding-box diagonal: the scene's length scale."""
        lo, hi = self.bbox
        return float(np.linalg.norm(hi - lo))

    @property
    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """Centre (3,) and radius of the sphere around :attr:`bbox`: light from infinity
        (directional, environment) enters through a disc of this radius."""
        lo, hi = self.bbox
        r = 0.5 * float(np.linalg.norm(hi - lo))
        return 0.5 * (lo + hi), (r if r > 0 else 1.0)

    @property
    def has_lights_at_infinity(self) -> bool:
        return bool(self.directional_lights) or self.environment is not None

    def replace(self, **changes) -> "Scene":
        return dataclasses.replace(self, **changes)
