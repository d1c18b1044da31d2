"""Mesh parts: the unit every shape and mesh reader produces and the builder consumes.

A :class:`MeshPart` holds float64 positions, optional normals / uvs / colours and int64
faces; the functions here transform, flip, flatten and repair parts.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .transforms import transform_normals, transform_points

__all__ = ["MeshPart", "flatten", "repair_normals", "transform_part", "flip_part"]


@dataclass
class MeshPart:
    positions: np.ndarray  # (n, 3) float64
    faces: np.ndarray  # (m, 3) int64
    normals: np.ndarray | None = None  # (n, 3)
    uvs: np.ndarray | None = None  # (n, 2)
    colors: np.ndarray | None = None  # (n, 3) linear RGB (vertex colours)
    material: str | None = None  # material name from the file (OBJ usemtl / GLB material)
    material_info: dict = field(default_factory=dict)  # extra per-part material data (GLB)

    @property
    def face_count(self) -> int:
        return int(self.faces.shape[0])

    def face_geometry(self):
        p = self.positions
        f = self.faces
        c = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
        ln = np.linalg.norm(c, axis=1)
        return c, ln  # unnormalised geometric normals, 2 * areas

    def area(self) -> float:
        return float(self.face_geometry()[1].sum() * 0.5)


def _unit_face_normals(part: MeshPart) -> np.ndarray:
    c, ln = part.face_geometry()
    out = np.zeros_like(c)
    ok = ln > 0
    out[ok] = c[ok] / ln[ok, None]
    out[~ok] = (0.0, 0.0, 1.0)
    return out


def flatten(part: MeshPart) -> MeshPart:
    """Unshare vertices so every face has its own three, with the flat (geometric) normal."""
    f = part.faces.reshape(-1)
    fn = _unit_face_normals(part)
    return replace(
        part,
        positions=part.positions[f],
        faces=np.arange(f.size, dtype=np.int64).reshape(-1, 3),
        normals=np.repeat(fn, 3, axis=0),
        uvs=None if part.uvs is None else part.uvs[f],
        colors=None if part.colors is None else part.colors[f],
    )


def repair_normals(part: MeshPart) -> tuple[MeshPart, int]:
    """Normalise vertex normals; replace zero / non-finite ones by area-weighted face normals."""
    n = part.normals
    ln = np.linalg.norm(n, axis=1)
    bad = ~(np.isfinite(ln) & (ln > 1e-20))
    nbad = int(bad.sum())
    n = np.where(bad[:, None], 0.0, n / np.where(bad, 1.0, ln)[:, None])
    if nbad:
        c, _ = part.face_geometry()
        acc = np.zeros_like(part.positions)
        for k in range(3):
            np.add.at(acc, part.faces[:, k], c)
        la = np.linalg.norm(acc, axis=1)
        fix = np.where(la[:, None] > 0, acc / np.where(la > 0, la, 1.0)[:, None], np.array([0.0, 0.0, 1.0]))
        n = np.where(bad[:, None], fix, n)
    return replace(part, normals=n), nbad


def transform_part(part: MeshPart, m: np.ndarray) -> MeshPart:
    if np.allclose(m, np.eye(4)):
        return part
    p = transform_points(m, part.positions)
    n = None if part.normals is None else transform_normals(m, part.normals)
    out = replace(part, positions=p, normals=n)
    if n is not None and np.linalg.det(m[:3, :3]) < 0:
        # a mirroring transform reverses the winding; the inverse-transpose normals keep
        # pointing "outside", and Mitsuba's front side is the shading normal's, so restore
        # a winding that agrees with the normals
        out = replace(out, faces=out.faces[:, ::-1].copy())
    return out


def flip_part(part: MeshPart) -> MeshPart:
    """``flip_normals``: reverse the winding (geometric normal) and negate shading normals."""
    return replace(
        part,
        faces=part.faces[:, ::-1].copy(),
        normals=None if part.normals is None else -part.normals,
    )
