"""Scene assembly: world-space mesh parts, materials and lights into one :class:`Scene`.

:class:`SceneBuilder` concatenates :class:`~aic_cl.scene.meshpart.MeshPart` s into the flat
arrays of :class:`aic_cl.scene.types.Scene` and runs the whole-scene checks (NaN
positions, zero-area lights, no light, degenerate triangles, default camera);
:class:`Diagnostics` collects the warnings every loader reports.  Parts without normals
(or added ``flat``) are shaded flat: their vertices are unshared per face.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace

import numpy as np

from ..errors import SceneError
from .meshpart import MeshPart, flatten, repair_normals
from .transforms import look_at
from .types import Camera, DirectionalLight, EnvironmentLight, Material, PointLight, Scene, SpotLight

__all__ = ["Diagnostics", "SceneBuilder", "default_camera"]

logger = logging.getLogger("aic_cl.scene")


class Diagnostics:
    """Collects warning strings (deduplicated by key) and logs each one once."""

    def __init__(self):
        self.messages: list[str] = []
        self._keys: set = set()

    def warn(self, message: str, key=None) -> None:
        k = message if key is None else key
        if k in self._keys:
            return
        self._keys.add(k)
        self.messages.append(message)
        logger.warning("%s", message)


@dataclass
class _Placed:
    part: MeshPart
    material: int
    emission: np.ndarray
    label: str


class SceneBuilder:
    """Accumulates world-space parts, materials and lights; :meth:`build` makes the Scene."""

    def __init__(self, file_label: str, diag: Diagnostics):
        self.file_label = file_label
        self.diag = diag
        self.materials: list[Material] = []
        self._material_index: dict = {}
        self.parts: list[_Placed] = []
        self.point_lights: list[PointLight] = []
        self.spot_lights: list[SpotLight] = []
        self.directional_lights: list[DirectionalLight] = []
        self.environment: EnvironmentLight | None = None

    def material(self, key, make) -> int:
        """Index of the material registered under ``key``, creating it with ``make()``."""
        if key in self._material_index:
            return self._material_index[key]
        self.materials.append(make())
        idx = len(self.materials) - 1
        self._material_index[key] = idx
        return idx

    def add(self, part: MeshPart, material: int, emission, label: str, flat: bool = False) -> None:
        """Add a world-space part; ``flat`` (or missing normals) unshares vertices."""
        if part.face_count == 0:
            self.diag.warn(f"{self.file_label}: {label}: has no triangles; skipped")
            return
        if not np.all(np.isfinite(part.positions)):
            bad = int((~np.isfinite(part.positions).all(axis=1)).sum())
            raise SceneError(f"{self.file_label}: {label}: {bad} vertex position(s) are NaN or infinite")
        if part.uvs is not None and not np.all(np.isfinite(part.uvs)):
            part = replace(part, uvs=np.nan_to_num(part.uvs, nan=0.0, posinf=0.0, neginf=0.0))
            self.diag.warn(f"{self.file_label}: {label}: non-finite texture coordinates set to 0")
        if flat or part.normals is None:
            part = flatten(part)
        else:
            part, nbad = repair_normals(part)
            if nbad:
                self.diag.warn(
                    f"{self.file_label}: {label}: {nbad} zero or non-finite vertex normal(s) replaced by "
                    "area-weighted face normals"
                )
            c, _ = part.face_geometry()
            nsum = part.normals[part.faces].sum(axis=1)
            wrong = np.sum(c * nsum, axis=1) < 0
            nwrong = int(wrong.sum())
            if nwrong:
                f = part.faces.copy()
                f[wrong] = f[wrong][:, ::-1]
                part = replace(part, faces=f)
                self.diag.warn(
                    f"{self.file_label}: {label}: {nwrong} triangle(s) wound against their vertex normals; "
                    "re-wound to follow the normals (Mitsuba's front / emitting side is the shading normal's)"
                )
        em = np.asarray(emission, np.float64).reshape(3)
        if np.any(em > 0):
            if not part.area() > 0:
                raise SceneError(f"{self.file_label}: {label}: area light has zero total area")
        self.parts.append(_Placed(part, material, em, label))

    def add_point_light(self, position, intensity) -> None:
        self.point_lights.append(PointLight(position=position, intensity=intensity))

    def build(self, camera: Camera | None, camera_size: tuple[int, int], max_depth: int, name: str,
              path: str, params: dict, param_names=()) -> Scene:
        if not self.parts:
            raise SceneError(f"{self.file_label}: the scene has no geometry (no shape could be loaded)")
        offs = np.cumsum([0] + [p.part.positions.shape[0] for p in self.parts])
        pos = np.concatenate([p.part.positions for p in self.parts]).astype(np.float32)
        nrm = np.concatenate([p.part.normals for p in self.parts]).astype(np.float32)
        uvs = np.concatenate(
            [p.part.uvs if p.part.uvs is not None else np.zeros((p.part.positions.shape[0], 2)) for p in self.parts]
        ).astype(np.float32)
        tris = np.concatenate([p.part.faces + o for p, o in zip(self.parts, offs[:-1])])
        if tris.max() > np.iinfo(np.int32).max:
            raise SceneError(f"{self.file_label}: too many vertices for int32 indices")
        tris = tris.astype(np.int32)
        counts = [p.part.face_count for p in self.parts]
        tri_mat = np.repeat(np.array([p.material for p in self.parts], np.int32), counts)
        tri_em = np.repeat(np.stack([p.emission for p in self.parts]).astype(np.float32), counts, axis=0)
        if not np.all(np.isfinite(pos)):
            raise SceneError(f"{self.file_label}: vertex positions overflow float32")
        # degenerate triangles (after float32 rounding, as the renderer sees them)
        p0, p1, p2 = pos[tris[:, 0]].astype(np.float64), pos[tris[:, 1]].astype(np.float64), pos[tris[:, 2]].astype(np.float64)
        area2 = np.linalg.norm(np.cross(p1 - p0, p2 - p0), axis=1)
        ndeg = int((area2 == 0).sum())
        if ndeg:
            self.diag.warn(f"{self.file_label}: {ndeg} degenerate (zero-area) triangle(s) out of {len(tris)}; kept")
        emissive = np.any(tri_em > 0, axis=1) & (area2 > 0)
        if not (emissive.any() or self.point_lights or self.spot_lights or self.directional_lights
                or self.environment is not None):
            raise SceneError(
                f"{self.file_label}: no light: the scene has no area emitter (emissive shape/material), "
                "point, spot, directional, constant or envmap emitter; the renderer simulates only those"
            )
        if camera is None:
            camera = default_camera(pos, camera_size)
            self.diag.warn(
                f"{self.file_label}: no camera in the file; using a default perspective camera "
                f"(fov_x {camera.fov_x:.0f} deg, {camera.width}x{camera.height}) looking along -z at the "
                f"bounding box from its +z side, origin {np.round(camera.origin, 4).tolist()}"
            )
        return Scene(
            positions=pos,
            normals=nrm,
            uvs=uvs,
            triangles=tris,
            tri_material=tri_mat,
            tri_emission=tri_em,
            materials=tuple(self.materials),
            point_lights=tuple(self.point_lights),
            camera=camera,
            max_depth=int(max_depth),
            name=name,
            path=path,
            params=dict(params),
            param_names=tuple(sorted(param_names)),
            warnings=tuple(self.diag.messages),
            spot_lights=tuple(self.spot_lights),
            directional_lights=tuple(self.directional_lights),
            environment=self.environment,
        )


def default_camera(positions: np.ndarray, size: tuple[int, int], fov_x: float = 45.0) -> Camera:
    """A camera framing the bounding box: looking along -z from the +z side, +y up.

    The origin is on the line through the box centre parallel to z, far enough that the
    box's bounding sphere fits in the smaller field of view.
    """
    p = np.asarray(positions, np.float64)
    lo, hi = p.min(axis=0), p.max(axis=0)
    c = 0.5 * (lo + hi)
    r = 0.5 * float(np.linalg.norm(hi - lo))
    if not r > 0:
        r = 1.0
    w, h = int(size[0]), int(size[1])
    half_x = math.radians(fov_x) * 0.5
    half_y = math.atan(math.tan(half_x) * h / w)
    half = min(half_x, half_y)
    dist = r / math.sin(half)
    origin = c + np.array([0.0, 0.0, dist])
    m = look_at(origin, c, [0.0, 1.0, 0.0])
    near = max(1e-6, 1e-4 * dist)
    far = 10.0 * (dist + r)
    return Camera(to_world=m, fov_x=fov_x, width=w, height=h, near=near, far=far)
