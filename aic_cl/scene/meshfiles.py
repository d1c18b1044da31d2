"""Mesh files: OBJ / PLY / GLB / glTF (via trimesh, with ``.gz`` support), Mitsuba
``.serialized``, OBJ ``.mtl``, and finding the files a scene names.

Conventions
-----------
* Texture coordinates are stored with ``v`` up (OBJ convention, ``(0, 0)`` = bottom-left of
  the image; :class:`~aic_cl.scene.types.Texture` flips ``v`` on lookup).  Mitsuba's ``obj``
  flips OBJ ``v`` on load (``flip_tex_coords``, default true) and then looks up with row 0 at
  ``v = 0``; the net mapping is the same, so OBJ uvs are used as they are.  PLY,
  serialized and the analytic shapes have no such flip in Mitsuba, so their ``v`` is
  replaced by ``1 - v`` to give the same picture.
* Normals: files' vertex normals are kept when present; the builder shades meshes without
  normals (or with ``face_normals``) flat.
* Vertex and face colours are sRGB-encoded 8-bit values, decoded to linear RGB.
"""

from __future__ import annotations

import gzip
import io
import os
import re
import struct
import zlib

import numpy as np

from ..errors import SceneError
from ..imageio import srgb_decode
from .meshpart import MeshPart, transform_part

__all__ = ["resolve_file", "mesh_type_of", "read_mesh_file", "read_serialized", "read_mtl"]


def resolve_file(folder: str, name: str) -> str | None:
    """``folder/name`` if it exists, else ``name + '.gz'``, else a case-insensitive match."""
    name = name.replace("\\", "/")
    cand = name if os.path.isabs(name) else os.path.join(folder, name)
    for c in (cand, cand + ".gz"):
        if os.path.isfile(c):
            return c
    d, base = os.path.split(cand)
    if os.path.isdir(d):
        low = base.lower()
        for entry in os.listdir(d):
            if entry.lower() in (low, low + ".gz") and os.path.isfile(os.path.join(d, entry)):
                return os.path.join(d, entry)
    return None


def _read_bytes(path: str) -> bytes:
    if path.lower().endswith(".gz"):
        with gzip.open(path, "rb") as fh:
            return fh.read()
    with open(path, "rb") as fh:
        return fh.read()


def mesh_type_of(path: str) -> str:
    p = path.lower()
    if p.endswith(".gz"):
        p = p[:-3]
    return os.path.splitext(p)[1].lstrip(".")


def _normalise_obj_text(data: bytes) -> bytes:
    """Work around trimesh 5.2.5 OBJ pitfalls.

    * lines written ``v<TAB>x y z`` are ignored by trimesh: every tab becomes a space;
    * trimesh finds ``mtllib`` with a plain text search, so a comment mentioning it derails
      material loading: comment lines are dropped;
    * relative (negative) face indices are not resolved correctly: they are rewritten as
      absolute indices (only when present; a line-by-line pass).
    """
    if b"\t" in data:
        data = data.replace(b"\t", b" ")
    data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    data = re.sub(rb"^[ ]*#.*$", b"", data, flags=re.M)
    if re.search(rb"^[ ]*f [^\n-]*-", data, flags=re.M):
        data = _absolute_indices(data)
    return data


def _absolute_indices(data: bytes) -> bytes:
    counts = {b"v": 0, b"vt": 0, b"vn": 0}
    which = (b"v", b"vt", b"vn")
    out = []
    for line in data.split(b"\n"):
        s = line.strip()
        head = s.split(b" ", 1)[0]
        if head in counts:
            counts[head] += 1
        elif head in (b"f", b"l", b"p") and b"-" in s:
            toks = s.split()
            new = [toks[0]]
            for t in toks[1:]:
                fields = t.split(b"/")
                for k, fv in enumerate(fields):
                    if fv.startswith(b"-") and k < 3:
                        fields[k] = str(counts[which[k]] + 1 + int(fv)).encode()
                new.append(b"/".join(fields))
            line = b" ".join(new)
        out.append(line)
    return b"\n".join(out)


class _NamesResolver:
    """A trimesh resolver that answers every ``.mtl`` request with a stub declaring the
    given material names (so trimesh keeps each part's ``usemtl`` name and its uvs, without
    reading real .mtl files or images; the real .mtl is parsed by :func:`read_mtl`)."""

    def __init__(self, names):
        self.stub = "".join(f"newmtl {n}\nKd 0.5 0.5 0.5\n\n" for n in names).encode()

    def get(self, name):
        if name.lower().endswith(".mtl"):
            return self.stub
        raise OSError(name)

    def __getitem__(self, name):
        return self.get(name)

    def get_base(self):
        return ""


def _trimesh_parts(loaded, source: str) -> list[MeshPart]:
    """Flatten a trimesh Trimesh / Scene into MeshParts (scene-graph transforms applied)."""
    import trimesh

    items = []
    if isinstance(loaded, trimesh.Scene):
        for node in loaded.graph.nodes_geometry:
            m, gname = loaded.graph.get(node)
            g = loaded.geometry.get(gname)
            if g is None:
                continue
            items.append((np.asarray(m, np.float64), g))
    else:
        items.append((np.eye(4), loaded))
    parts = []
    for m, g in items:
        if not isinstance(g, trimesh.Trimesh) or len(g.faces) == 0:
            continue
        pos = np.asarray(g.vertices, np.float64)
        faces = np.asarray(g.faces, np.int64)
        normals = None
        cached = g._cache.cache.get("vertex_normals") if hasattr(g, "_cache") else None
        if cached is not None and len(cached) == len(pos):
            normals = np.asarray(cached, np.float64)
        uvs = None
        colors = None
        mat_name = None
        info = {}
        vis = g.visual
        kind = getattr(vis, "kind", None)
        if kind == "texture" or hasattr(vis, "uv"):
            uv = getattr(vis, "uv", None)
            if uv is not None and len(uv) == len(pos):
                uvs = np.asarray(uv, np.float64)[:, :2]
            mat = getattr(vis, "material", None)
            if mat is not None:
                mat_name = getattr(mat, "name", None)
                bcf = getattr(mat, "baseColorFactor", None)
                if bcf is not None:
                    b = np.asarray(bcf, np.float64).reshape(-1)[:3]
                    if np.asarray(bcf).dtype.kind in "ui":
                        b = b / 255.0
                    info["base_color"] = b
                emf = getattr(mat, "emissiveFactor", None)
                if emf is not None:
                    info["emission"] = np.asarray(emf, np.float64).reshape(-1)[:3]
                if getattr(mat, "baseColorTexture", None) is not None:
                    info["has_texture"] = True
        elif kind == "vertex":
            vc = np.asarray(vis.vertex_colors, np.float64)[:, :3] / 255.0
            colors = srgb_decode(vc)
        elif kind == "face":
            fc = np.asarray(vis.face_colors, np.float64)[:, :3] / 255.0
            info["face_colors"] = srgb_decode(fc)
        part = MeshPart(pos, faces, normals, uvs, colors, mat_name, info)
        if not np.allclose(m, np.eye(4)):
            part = transform_part(part, m)
        parts.append(part)
    if not parts:
        raise SceneError(f"{source}: no triangles in the mesh file")
    return parts


def read_mesh_file(path: str, source: str, want_materials: bool = False) -> tuple[list[MeshPart], list[str]]:
    """Read an OBJ / PLY / GLB / glTF file (optionally ``.gz``) via trimesh.

    Returns the parts (one per material for OBJ/GLB) and the ``mtllib`` names of an OBJ.
    ``source`` prefixes error messages.  trimesh never reads the real ``.mtl`` (a stub with
    the ``usemtl`` names is served instead, see :class:`_NamesResolver`); callers that want
    the materials (bare OBJ: ``want_materials``) parse the returned ``mtllib`` files with
    :func:`read_mtl`.
    """
    import trimesh

    ftype = mesh_type_of(path)
    if ftype not in ("obj", "ply", "glb", "gltf", "stl", "off"):
        raise SceneError(f"{source}: unsupported mesh file type '.{ftype}' ({os.path.basename(path)})")
    try:
        data = _read_bytes(path)
    except (OSError, EOFError, zlib.error) as e:
        raise SceneError(f"{source}: cannot read '{path}': {e}") from None
    mtllibs: list[str] = []
    folder = os.path.dirname(os.path.abspath(path))
    kwargs = {}
    if ftype == "obj":
        data = _normalise_obj_text(data)
        mtllibs = [m.decode("utf-8", "replace").strip() for m in re.findall(rb"^[ ]*mtllib[ ]+(.+?)[ ]*$", data, re.M)]
        data = re.sub(rb"^[ ]*mtllib[ ].*$", b"", data, flags=re.M)
        names = sorted({m.strip() for m in re.findall(rb"^[ ]*usemtl[ ]+(.+?)[ ]*$", data, re.M)})
        if names:
            data = b"mtllib __names__.mtl\n" + data
            kwargs["resolver"] = _NamesResolver([n.decode("utf-8", "replace") for n in names])
    elif ftype == "gltf":
        kwargs["resolver"] = trimesh.resolvers.FilePathResolver(folder + os.sep)
    try:
        loaded = trimesh.load(io.BytesIO(data), file_type=ftype, process=False, **kwargs)
    except SceneError:
        raise
    except Exception as e:  # trimesh raises many kinds
        raise SceneError(f"{source}: cannot parse '{os.path.basename(path)}' as {ftype.upper()}: {e}") from None
    parts = _trimesh_parts(loaded, source)
    for p in parts:
        if p.faces.size and (p.faces.min() < 0 or p.faces.max() >= len(p.positions)):
            raise SceneError(f"{source}: face indices out of range in '{os.path.basename(path)}'")
    return parts, mtllibs


def read_serialized(path: str, shape_index: int, source: str) -> MeshPart:
    """One shape of a Mitsuba ``.serialized`` file (format versions 3 and 4)."""
    try:
        with open(path, "rb") as fh:
            blob = fh.read()
    except OSError as e:
        raise SceneError(f"{source}: cannot read '{path}': {e}") from None
    try:
        count = struct.unpack_from("<I", blob, len(blob) - 4)[0]
        if not (0 <= shape_index < count):
            raise SceneError(f"{source}: shape_index {shape_index} out of range: the file has {count} shapes")
        magic, version = struct.unpack_from("<HH", blob, 0)
        if magic != 0x041C or version not in (3, 4):
            raise SceneError(f"{source}: '{os.path.basename(path)}' is not a Mitsuba serialized mesh (v3/v4)")
        if version == 4:
            offs = struct.unpack_from(f"<{count}Q", blob, len(blob) - 4 - 8 * count)
        else:
            offs = struct.unpack_from(f"<{count}I", blob, len(blob) - 4 - 4 * count)
        start = offs[shape_index]
        magic, version = struct.unpack_from("<HH", blob, start)
        if magic != 0x041C:
            raise SceneError(f"{source}: corrupt serialized file (bad shape header)")
        raw = zlib.decompressobj().decompress(blob[start + 4:])
        pos = 0
        flags = struct.unpack_from("<I", raw, pos)[0]
        pos += 4
        if version >= 4:
            end = raw.index(b"\0", pos)
            pos = end + 1
        nv, nt = struct.unpack_from("<QQ", raw, pos)
        pos += 16
        dt = np.float64 if flags & 0x2000 else np.float32

        def take(n, dtype, cols):
            nonlocal pos
            a = np.frombuffer(raw, dtype=dtype, count=n * cols, offset=pos).reshape(n, cols)
            pos += a.nbytes
            return a.astype(np.float64) if dtype in (np.float32, np.float64) else a

        p = take(nv, dt, 3)
        n = take(nv, dt, 3) if flags & 0x0001 else None
        uv = take(nv, dt, 2) if flags & 0x0002 else None
        take(nv, dt, 3) if flags & 0x0008 else None
        idt = np.uint64 if nv > 0xFFFFFFFF else np.uint32
        f = take(nt, idt, 3).astype(np.int64)
    except SceneError:
        raise
    except (struct.error, ValueError, zlib.error, IndexError) as e:
        raise SceneError(f"{source}: corrupt serialized file '{os.path.basename(path)}': {e}") from None
    if f.size and f.max() >= nv:
        raise SceneError(f"{source}: face indices out of range in '{os.path.basename(path)}'")
    if flags & 0x0010:  # face normals requested by the file
        n = None
    if uv is not None:
        uv = np.stack([uv[:, 0], 1.0 - uv[:, 1]], axis=1)
    return MeshPart(p, f, n, uv)


def read_mtl(path: str) -> dict[str, dict]:
    """Minimal MTL parser (full precision): Kd, Ke, Ks, d, Tr, Tf, illum, map_Kd per material."""
    mats: dict[str, dict] = {}
    cur = None
    with open(path, "rb") as fh:
        text = fh.read().decode("utf-8", "replace")
    for line in text.splitlines():
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.split(None, 1)
        key = parts[0].lower()
        rest = parts[1].strip() if len(parts) > 1 else ""
        if key == "newmtl":
            cur = mats.setdefault(rest, {})
            continue
        if cur is None:
            continue
        if key in ("kd", "ke", "ks", "tf"):
            try:
                v = [float(x) for x in rest.split()[:3]]
            except ValueError:
                continue
            if len(v) == 1:
                v = v * 3
            if len(v) == 3:
                cur[key] = np.array(v)
        elif key in ("d", "tr", "illum"):
            try:
                cur[key] = float(rest.split()[0])
            except (ValueError, IndexError):
                pass
        elif key == "map_kd":
            # drop options such as "-s 1 1 1" / "-bm 0.5"; the file name is what is left
            toks = rest.split()
            i = 0
            nargs = {"-s": 3, "-o": 3, "-t": 3, "-bm": 1, "-mm": 2, "-blendu": 1, "-blendv": 1,
                     "-clamp": 1, "-texres": 1, "-imfchan": 1, "-boost": 1, "-cc": 1}
            while i < len(toks) and toks[i].startswith("-"):
                i += 1 + nargs.get(toks[i].lower(), 0)
            if i < len(toks):
                cur["map_kd"] = " ".join(toks[i:])
    return mats
