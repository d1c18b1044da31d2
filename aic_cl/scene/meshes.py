"""Mesh files (via trimesh, with ``.gz`` support), analytic shapes, textures, and scene assembly.

Everything here works on :class:`MeshPart` (float64 positions, optional normals / uvs /
colours, int64 faces) and ends in :class:`SceneBuilder`, which concatenates parts into the
flat arrays of :class:`aic_cl.scene.types.Scene` and runs the whole-scene checks
(no light, degenerate triangles, default camera).

Conventions
-----------
* Texture coordinates are stored with ``v`` up (OBJ convention, ``(0, 0)`` = bottom-left of
  the image; :class:`~aic_cl.scene.types.Texture` flips ``v`` on lookup).  Mitsuba's ``obj``
  flips OBJ ``v`` on load (``flip_tex_coords``, default true) and then looks up with row 0 at
  ``v = 0``; the net mapping is the same, so OBJ uvs are used as they are.  PLY,
  serialized and the analytic shapes have no such flip in Mitsuba, so their ``v`` is
  replaced by ``1 - v`` here to give the same picture.
* Analytic shapes are tessellated: ``rectangle`` (2 triangles), ``cube`` (12, flat),
  ``sphere`` (UV sphere, 48 x 24 -> 2208 triangles, smooth normals), ``disk`` (128-segment
  fan).  Sphere and disk vertices are scaled outwards slightly so that the tessellated area
  equals the analytic one (4 pi r^2, pi r^2): area lights keep Mitsuba's emitted power.
* Normals: files' vertex normals are used when present (and ``face_normals`` is off);
  meshes without normals are shaded flat (vertices unshared per face).
"""

from __future__ import annotations

import gzip
import io
import logging
import math
import os
import re
import struct
import zlib
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import SceneError
from ..imageio import ImageReadError, read_linear, srgb_decode
from .transforms import look_at, transform_normals, transform_points
from .types import Camera, DirectionalLight, EnvironmentLight, Material, PointLight, Scene, SpotLight, Texture

__all__ = [
    "Diagnostics",
    "MeshPart",
    "SceneBuilder",
    "rectangle",
    "cube",
    "sphere",
    "disk",
    "read_mesh_file",
    "read_serialized",
    "read_mtl",
    "load_texture",
    "resolve_file",
]

logger = logging.getLogger("aic_cl.scene")


# --------------------------------------------------------------------------------------
# warnings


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


# --------------------------------------------------------------------------------------
# mesh parts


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


# --------------------------------------------------------------------------------------
# analytic shapes (local space, Mitsuba's definitions)


def rectangle() -> MeshPart:
    """[-1, 1]^2 at z = 0, normal +z, 2 triangles."""
    p = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]])
    uv_mi = (p[:, :2] + 1.0) * 0.5
    return MeshPart(
        positions=p,
        faces=np.array([[0, 1, 2], [2, 3, 0]], np.int64),
        normals=np.tile([0.0, 0.0, 1.0], (4, 1)),
        uvs=np.stack([uv_mi[:, 0], 1.0 - uv_mi[:, 1]], axis=1),
    )


def cube() -> MeshPart:
    """[-1, 1]^3, outward normals, 12 triangles, 24 vertices (no sharing between faces)."""
    ps, ns, uvs, fs = [], [], [], []
    for axis in range(3):
        for sign in (1.0, -1.0):
            n = np.zeros(3)
            n[axis] = sign
            u_ax, v_ax = [a for a in range(3) if a != axis]
            # choose tangent u, v so that u x v = n (counter-clockwise seen from outside)
            u = np.zeros(3)
            v = np.zeros(3)
            u[u_ax] = 1.0
            v[v_ax] = 1.0
            if np.dot(np.cross(u, v), n) < 0:
                u = -u
            base = len(ps) * 4
            quad = [n - u - v, n + u - v, n + u + v, n - u + v]
            ps.append(np.array(quad))
            ns.append(np.tile(n, (4, 1)))
            uvs.append(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]))
            fs.append(np.array([[0, 1, 2], [2, 3, 0]]) + base)
    return MeshPart(
        positions=np.concatenate(ps),
        faces=np.concatenate(fs).astype(np.int64),
        normals=np.concatenate(ns),
        uvs=np.concatenate(uvs),
    )


def sphere(n_phi: int = 48, n_theta: int = 24) -> MeshPart:
    """Unit sphere at the origin: UV sphere, smooth outward normals, area 4 pi exactly."""
    th = np.linspace(0.0, math.pi, n_theta + 1)
    ph = np.linspace(0.0, 2.0 * math.pi, n_phi + 1)
    T, P = np.meshgrid(th, ph, indexing="ij")  # (n_theta+1, n_phi+1)
    d = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], axis=-1).reshape(-1, 3)
    d[np.abs(d) < 1e-15] = 0.0
    uv_mi = np.stack([P / (2 * math.pi), T / math.pi], axis=-1).reshape(-1, 2)
    idx = np.arange((n_theta + 1) * (n_phi + 1)).reshape(n_theta + 1, n_phi + 1)
    a = idx[:-1, :-1]
    b = idx[1:, :-1]
    c = idx[1:, 1:]
    e = idx[:-1, 1:]
    # going down in theta (b) then along phi (c) is counter-clockwise seen from outside
    t1 = np.stack([a, b, c], axis=-1)[:-1, :]  # b, c coincide at the south pole: skip that row
    t2 = np.stack([a, c, e], axis=-1)[1:, :]  # a, e coincide at the north pole
    faces = np.concatenate([t1.reshape(-1, 3), t2.reshape(-1, 3)]).astype(np.int64)
    part = MeshPart(positions=d, faces=faces, normals=d.copy(), uvs=np.stack([uv_mi[:, 0], 1 - uv_mi[:, 1]], 1))
    c_, _ = part.face_geometry()
    cen = d[faces].mean(axis=1)
    if np.mean(np.sum(c_ * cen, axis=1) > 0) < 0.5:
        part = replace(part, faces=faces[:, ::-1].copy())
    s = math.sqrt(4.0 * math.pi / part.area())
    return replace(part, positions=part.positions * s)


def disk(segments: int = 128) -> MeshPart:
    """Unit disk at z = 0, normal +z, triangle fan; area pi exactly."""
    ph = np.linspace(0.0, 2.0 * math.pi, segments + 1)[:-1]
    ring = np.stack([np.cos(ph), np.sin(ph), np.zeros_like(ph)], axis=1)
    p = np.concatenate([np.zeros((1, 3)), ring])
    i = np.arange(segments)
    faces = np.stack([np.zeros_like(i), 1 + i, 1 + (i + 1) % segments], axis=1).astype(np.int64)
    r = np.linalg.norm(p[:, :2], axis=1)
    phi = np.mod(np.arctan2(p[:, 1], p[:, 0]), 2 * math.pi) / (2 * math.pi)
    part = MeshPart(positions=p, faces=faces, normals=np.tile([0.0, 0.0, 1.0], (len(p), 1)),
                    uvs=np.stack([r, 1.0 - phi], axis=1))
    s = math.sqrt(math.pi / part.area())
    return replace(part, positions=part.positions * np.array([s, s, 1.0]))


# --------------------------------------------------------------------------------------
# files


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


# --------------------------------------------------------------------------------------
# textures


_TEXTURE_CACHE: dict = {}


def load_texture(path: str, filter: str, raw: bool, source: str) -> Texture:
    """Read an image (:func:`aic_cl.imageio.read_linear`) into a linear-RGB :class:`Texture`.

    Integer images are sRGB-encoded (decoded) unless ``raw``; float images (EXR, HDR) are
    linear.  Grey images are replicated, alpha is dropped.
    """
    key = (os.path.abspath(path), os.path.getmtime(path), filter, raw)
    hit = _TEXTURE_CACHE.get(key)
    if hit is not None:
        return hit
    try:
        px = read_linear(path, raw=raw)
    except ImageReadError as e:
        raise SceneError(f"{source}: cannot read texture '{path}': {e.reason}") from None
    img = px[:, :, :3] if px.shape[2] >= 3 else np.repeat(px[:, :, :1], 3, axis=2)
    img = np.ascontiguousarray(img, dtype=np.float32)
    if not np.all(np.isfinite(img)):
        raise SceneError(f"{source}: texture '{path}' contains NaN/Inf pixels")
    tex = Texture(image=img, filename=path, filter=filter)
    if len(_TEXTURE_CACHE) > 64:
        _TEXTURE_CACHE.clear()
    _TEXTURE_CACHE[key] = tex
    return tex


# --------------------------------------------------------------------------------------
# assembly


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
              path: str, params: dict) -> Scene:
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
