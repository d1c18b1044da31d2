"""``load_scene``: the one entry point that turns a scene file into a :class:`Scene`.

Dispatch on the file name:

* ``.xml`` -> the Mitsuba XML subset (:mod:`aic_cl.scene.mitsuba`, which documents what
  is supported, what warns and what raises).
* ``.obj``, ``.ply``, ``.glb``, ``.gltf``, each optionally ``.gz`` -> a bare mesh via trimesh.

Bare meshes
-----------
* OBJ: one part per ``usemtl`` material.  The ``.mtl`` is parsed here at full precision
  (trimesh keeps Kd only as 8-bit): ``Kd`` -> reflectance (clamped to [0, 1] with a
  warning), ``Ke`` -> area emission, ``map_Kd`` -> texture (mesh uvs; a missing image is an
  error).  Transparency (``d`` < 1, ``Tr`` > 0, ``illum`` 4/6/7/9) and specular ``Ks`` are
  not simulated (one warning each).  A missing ``.mtl`` warns and gives grey 0.5.
  Lines written ``v<TAB>x y z`` (ignored by trimesh 5.2.5) are normalised before parsing.
* PLY: per-face colours (or per-vertex colours averaged over each face) split the mesh
  into one material per distinct colour (up to 256; more are averaged, with a warning);
  without colours, grey 0.5.
* GLB / glTF: the material's base colour factor (textures are not read: warning) and
  emissive factor.
* Materials of bare meshes are two-sided (mesh files carry no sidedness); emission is
  on the front side (the side of the winding's normal) only.
* Camera: none is stored in these files, so a default one is made (with a warning):
  ``fov_x`` = 45 degrees (or param ``fov``), film ``resx`` x ``resy`` params (default
  768 x 576), looking along -z at the bounding box centre from its +z side, far enough
  for the bounding sphere to fit.  ``max_depth`` param (default -1) is honoured.
* No emissive material and no light: ``SceneError`` "no light".

``Scene.params`` holds the final parameters as strings (for XML: every ``<default>``,
overridden by and merged with the ``load_scene`` keyword arguments).
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import SceneError
from .builder import Diagnostics, SceneBuilder, default_camera
from .meshfiles import read_mesh_file, read_mtl, resolve_file
from .meshpart import MeshPart
from .mitsuba import load_mitsuba_xml
from .mitsuba.parser import _param_str
from .textures import load_texture
from .types import Material, Scene

__all__ = ["load_scene", "MESH_EXTENSIONS"]

MESH_EXTENSIONS = ("obj", "ply", "glb", "gltf")


def load_scene(path, **params) -> Scene:
    """Load a Mitsuba XML scene or a bare mesh file; see the module docstring."""
    path = os.fspath(path)
    label = os.path.basename(path) or path
    low = path.lower()
    base = low[:-3] if low.endswith(".gz") else low
    ext = os.path.splitext(base)[1].lstrip(".")
    if ext != "xml" and ext not in MESH_EXTENSIONS:
        raise SceneError(
            f"{label}: unsupported scene file type (use .xml, or a mesh: "
            f"{', '.join('.' + e for e in MESH_EXTENSIONS)}, optionally .gz)"
        )
    if not os.path.isfile(path):
        if os.path.isdir(path):
            raise SceneError(f"{label}: is a directory, not a scene file")
        raise SceneError(f"{label}: scene file not found: '{path}'")
    if ext == "xml":
        if low.endswith(".gz"):
            raise SceneError(f"{label}: compressed XML scenes are not supported; gunzip it first")
        return load_mitsuba_xml(path, params)
    return _load_bare_mesh(path, ext, params)


#: the parameters a bare mesh's loader reads
MESH_PARAMS = ("fov", "max_depth", "resx", "resy")


def _int_param(params, name, default, label):
    if name not in params:
        return default
    try:
        f = float(params[name])
        if f != int(f):
            raise ValueError
        return int(f)
    except (TypeError, ValueError):
        raise SceneError(f"{label}: parameter {name}={params[name]!r} is not an integer") from None


def _load_bare_mesh(path: str, ext: str, params: dict) -> Scene:
    label = os.path.basename(path)
    folder = os.path.dirname(os.path.abspath(path))
    diag = Diagnostics()
    builder = SceneBuilder(label, diag)
    width = _int_param(params, "resx", 768, label)
    height = _int_param(params, "resy", 576, label)
    max_depth = _int_param(params, "max_depth", -1, label)
    if width < 1 or height < 1:
        raise SceneError(f"{label}: film size {width}x{height} must be positive")
    if max_depth < -1 or max_depth == 0:
        raise SceneError(f"{label}: max_depth {max_depth}: use -1 (unbounded) or a positive depth")
    fov = 45.0
    if "fov" in params:
        try:
            fov = float(params["fov"])
        except (TypeError, ValueError):
            raise SceneError(f"{label}: parameter fov={params['fov']!r} is not a number") from None
        if not 0 < fov < 180:
            raise SceneError(f"{label}: parameter fov={fov} must lie in (0, 180)")

    parts, mtllibs = read_mesh_file(path, label, want_materials=(ext == "obj"))
    mtl: dict[str, dict] = {}
    mtl_dir: dict[str, str] = {}
    if ext == "obj":
        for lib in mtllibs:
            mp = resolve_file(folder, lib)
            if mp is None:
                diag.warn(f"{label}: mtllib '{lib}' not found; its materials are grey 0.5")
                continue
            for k, v in read_mtl(mp).items():
                mtl[k] = v
                mtl_dir[k] = os.path.dirname(mp)
        _add_obj_parts(builder, diag, label, parts, mtl, mtl_dir, bool(mtllibs))
    else:
        _add_colour_parts(builder, diag, label, ext, parts)

    scene = builder.build(None, (width, height), max_depth, name=os.path.basename(path).split(".")[0],
                          path=os.path.abspath(path), params={k: _param_str(v) for k, v in params.items()},
                          param_names=MESH_PARAMS)
    if fov != 45.0:
        cam = default_camera(scene.positions, (width, height), fov_x=fov)
        scene = scene.replace(camera=cam)
    return scene


def _clamp_refl(diag, label, what, kd):
    kd = np.asarray(kd, np.float64)
    if np.any(np.isnan(kd)):
        raise SceneError(f"{label}: {what}: reflectance is NaN")
    if np.any(kd < 0) or np.any(kd > 1):
        c = np.clip(kd, 0, 1)
        diag.warn(f"{label}: {what}: reflectance {np.round(kd, 4).tolist()} outside [0, 1] clamped to "
                  f"{np.round(c, 4).tolist()} (energy conservation)")
        kd = c
    return kd


def _add_obj_parts(builder, diag, label, parts, mtl, mtl_dir, had_mtllib):
    specular = []
    for part in parts:
        name = part.material
        info = mtl.get(name) if name is not None else None
        if info is None:
            if mtl and had_mtllib:
                diag.warn(f"{label}: material '{name}' is not defined in the .mtl; grey 0.5 used",
                          key=("undef", name))
            what = f"material '{name}'" if name else "material"
            mi = builder.material(("obj", name), lambda: Material(name=name or "default",
                                                                   reflectance=np.full(3, 0.5), twosided=True))
            builder.add(part, mi, np.zeros(3), f"{what} part")
            continue
        what = f"material '{name}'"
        kd = _clamp_refl(diag, label, what, info.get("kd", np.full(3, 0.5)))
        ke = np.asarray(info.get("ke", np.zeros(3)), np.float64)
        if np.any(np.isnan(ke)) or np.any(ke < 0):
            raise SceneError(f"{label}: {what}: emission Ke {ke.tolist()} must be finite and non-negative")
        tex = None
        if "map_kd" in info:
            tp = resolve_file(mtl_dir[name], info["map_kd"])
            if tp is None:
                raise SceneError(f"{label}: {what}: texture file '{info['map_kd']}' (map_Kd) not found")
            tex = load_texture(tp, "bilinear", False, f"{label}: {what}")
            if part.uvs is None:
                diag.warn(f"{label}: {what}: has a texture but the faces have no texture coordinates; "
                          "the texel at uv (0, 0) is used", key=("nouv", name))
        if info.get("d", 1.0) < 1.0 or info.get("tr", 0.0) > 0.0 or int(info.get("illum", 2)) in (4, 6, 7, 9):
            diag.warn(f"{label}: {what}: transparency / refraction is not simulated; treated as opaque diffuse "
                      f"with Kd {np.round(kd, 4).tolist()}", key=("transp", name))
        if np.any(np.asarray(info.get("ks", np.zeros(3))) > 0):
            specular.append(name)
        mi = builder.material(("obj", name), lambda: Material(name=name, reflectance=kd, texture=tex, twosided=True))
        builder.add(part, mi, ke, what)
    if specular:
        diag.warn(f"{label}: specular reflection (Ks) is not simulated; {len(specular)} material(s) use Kd only: "
                  f"{', '.join(sorted(set(specular))[:8])}{' ...' if len(set(specular)) > 8 else ''}")


def _add_colour_parts(builder, diag, label, ext, parts):
    for i, part in enumerate(parts):
        info = part.material_info
        what = f"part {i}" + (f" (material '{part.material}')" if part.material else "")
        face_rgb = None
        if "face_colors" in info:
            face_rgb = np.asarray(info["face_colors"])
        elif part.colors is not None:
            face_rgb = part.colors[part.faces].mean(axis=1)
        em = np.zeros(3)
        if "emission" in info:
            em = np.asarray(info["emission"], np.float64)
            if np.any(np.isnan(em)) or np.any(em < 0):
                raise SceneError(f"{label}: {what}: emissive factor {em.tolist()} must be finite and non-negative")
        if info.get("has_texture"):
            diag.warn(f"{label}: {ext.upper()} base-colour textures are not read; the base colour factor is used",
                      key=("gltex",))
        if face_rgb is not None:
            q = np.round(np.clip(face_rgb, 0, 1) * 255).astype(np.int64)
            keys = q[:, 0] * 65536 + q[:, 1] * 256 + q[:, 2]
            uniq, inv = np.unique(keys, return_inverse=True)
            if len(uniq) > 256:
                diag.warn(f"{label}: {what}: {len(uniq)} distinct vertex/face colours; only one colour per "
                          "material is simulated, so their mean is used")
                uniq = uniq[:1]
                inv = np.zeros(len(keys), np.int64)
                colours = [face_rgb.mean(axis=0)]
            else:
                colours = [face_rgb[inv == k].mean(axis=0) for k in range(len(uniq))]
            for k, col in enumerate(colours):
                sel = np.nonzero(inv == k)[0]
                sub = MeshPart(part.positions, part.faces[sel], part.normals, part.uvs)
                col = _clamp_refl(diag, label, what, col)
                key = ("colour", tuple(np.round(col, 6)))
                mi = builder.material(key, lambda: Material(name=f"colour {np.round(col, 3).tolist()}",
                                                            reflectance=col, twosided=True))
                builder.add(sub, mi, em, what)
            continue
        base = _clamp_refl(diag, label, what, info.get("base_color", np.full(3, 0.5)))
        key = ("base", part.material, tuple(np.round(base, 6)))
        mi = builder.material(key, lambda: Material(name=part.material or "default", reflectance=base, twosided=True))
        builder.add(part, mi, em, what)
