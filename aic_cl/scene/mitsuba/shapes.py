"""Shape plugins: mesh files (``obj``, ``ply``, ``serialized``), the analytic shapes, and
their bsdf and area emitter; each shape becomes one world-space part of the builder.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..meshfiles import read_mesh_file, read_serialized, resolve_file
from ..meshpart import MeshPart, flip_part, transform_part
from ..shapes import cube, disk, rectangle, sphere
from ..transforms import scale as scale_m, translate
from ..types import Material
from .bsdfs import bsdf, material_index, nested_bsdfs
from .textures import colour

if TYPE_CHECKING:
    from .parser import Parser

__all__ = ["shape"]


def shape(ps: Parser, el):
    t = ps.attr(el, "type")
    sid = ps.attr(el, "id")
    p = ps.props(el)
    label = ps.where(el)
    if t in ("instance", "shapegroup"):
        ps.warn(f"{label}: shape type '{t}' (instancing) is not supported; skipped", key=("shape", t, sid))
        return
    m = ps.get_transform(p, "to_world")
    face_normals = ps.get_bool(p, "face_normals", False)
    flip = ps.get_bool(p, "flip_normals", False)
    if t in ("obj", "ply"):
        fname = ps.get_str(p, "filename", None)
        if fname is None:
            ps.fail(el, "missing <string name=\"filename\">")
        fpath = resolve_file(ps.folder, fname)
        if fpath is None:
            ps.fail(el, f"mesh file '{fname}' not found (also tried '{fname}.gz')")
        label = f"{label} ({fname})"
        parts, _ = read_mesh_file(fpath, f"{ps.label}: {label}", want_materials=False)
        part = _concat(parts)
        flip_tc = ps.get_bool(p, "flip_tex_coords", True) if t == "obj" else False
        if part.uvs is not None and not flip_tc:
            part.uvs = np.stack([part.uvs[:, 0], 1.0 - part.uvs[:, 1]], axis=1)
    elif t == "serialized":
        fname = ps.get_str(p, "filename", None)
        if fname is None:
            ps.fail(el, "missing <string name=\"filename\">")
        fpath = resolve_file(ps.folder, fname)
        if fpath is None:
            ps.fail(el, f"mesh file '{fname}' not found")
        label = f"{label} ({fname})"
        part = read_serialized(fpath, ps.get_int(p, "shape_index", 0), f"{ps.label}: {label}")
    elif t == "rectangle":
        part = rectangle()
    elif t == "cube":
        part = cube()
    elif t == "disk":
        part = disk()
    elif t == "sphere":
        center = ps.get_point(p, "center", np.zeros(3))
        radius = ps.get_float(p, "radius", 1.0)
        if not radius > 0:
            ps.fail(p["radius"], f"sphere radius must be positive, got {radius}")
        m = m @ translate(center) @ scale_m([radius])
        part = sphere()
    else:
        ps.warn(f"{label}: shape type '{t}' is not supported; skipped", key=("shape", t, sid))
        return
    part = transform_part(part, m)
    if flip:
        part = flip_part(part)
    # bsdf
    nested = nested_bsdfs(ps, el)
    if len(nested) > 1:
        ps.warn(f"{label}: several bsdfs; the first is used")
    if nested:
        b = bsdf(ps, nested[0])
        mat = material_index(ps, b, id(nested[0]))
    else:
        mat = ps.builder.material(
            "__default__", lambda: Material(name="default", reflectance=np.full(3, 0.5), twosided=False)
        )
    # emitters
    em = np.zeros(3)
    for c in el:
        if c.tag == "emitter":
            et = ps.attr(c, "type")
            if et != "area":
                ps.warn(f"{ps.where(c)} inside {label}: emitter type '{et}' is not simulated yet, ignored",
                        key=("emitter", et))
                continue
            ep = ps.props(c)
            em = np.asarray(colour(ps, c, ep, "radiance", np.ones(3), emitter=True, allow_texture=False))
            if np.any(em < 0) or not np.all(np.isfinite(em)):
                ps.fail(c, f"radiance {em.tolist()} must be finite and non-negative")
            if not np.any(em > 0):
                ps.warn(f"{label}: area emitter with zero radiance emits nothing")
        elif c.tag == "medium":
            ps.warn("participating media are not simulated; <medium> ignored", key=("medium",))
    for k in p:
        if k in ("interior", "exterior"):
            ps.warn("participating media are not simulated; <medium> ignored", key=("medium",))
    ps.builder.add(part, mat, em, label, flat=face_normals or t in ("rectangle", "cube", "disk"))


def _concat(parts: list[MeshPart]) -> MeshPart:
    if len(parts) == 1:
        return parts[0]
    offs = np.cumsum([0] + [len(q.positions) for q in parts])
    has_n = all(q.normals is not None for q in parts)
    has_uv = all(q.uvs is not None for q in parts)
    return MeshPart(
        positions=np.concatenate([q.positions for q in parts]),
        faces=np.concatenate([q.faces + o for q, o in zip(parts, offs[:-1])]),
        normals=np.concatenate([q.normals for q in parts]) if has_n else None,
        uvs=np.concatenate([q.uvs for q in parts]) if has_uv else None,
    )
