"""Rebuild the mesh files of the paper's scenes (sibenik, conference) from the source data.

Usage (from the repository root)::

    python scenes/tools/make_paper_scenes.py [--src /work/shared/scenes]

``--src`` is the folder holding ``sibenik/`` and ``conference/`` as described in its
``SOURCES.md``.  The outputs are deterministic (gzip without time stamps), so a rebuild
from the same sources gives identical files:

* ``scenes/sibenik/meshes/<material>.obj.gz``: ``sibenik_75k.obj.gz`` (75,284 triangles, the
  paper's) split by ``usemtl``, one file per material; vertex lines are copied as they are
  (same text, same precision), faces re-indexed to each file's own vertices, order kept.
* ``scenes/sibenik/meshes/window_panes.obj.gz``: the window lights, one quad per window
  opening (see :func:`sibenik_window_panes`), front side facing the interior.
* ``scenes/conference/meshes/<material>.obj.gz``: ``conference.obj.gz`` (331,179 triangles,
  geometry only) split by the material assignment of :func:`conference_materials`.

Neither source mesh has normals or texture coordinates, so the OBJ files have none either
(the loader shades them flat).  Zero-area triangles of the sources (9 in sibenik, 53,627 in
conference, after float32 rounding) are kept: they belong to the paper's triangle counts.
This script is not part of the library; it needs numpy and scipy only.
"""

from __future__ import annotations

import argparse
import gzip
import os
from collections import defaultdict

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SCENES = os.path.dirname(HERE)


# --------------------------------------------------------------------------------------
# OBJ reading / writing


def read_obj_gz(path):
    """(vertex lines as text, vertex array (V, 3), faces (T, 3) 0-based, material name per face)."""
    vlines, verts, faces, mats = [], [], [], []
    cur = None
    with gzip.open(path, "rt") as fh:
        for line in fh:
            t = line.split()
            if not t:
                continue
            if t[0] == "v":
                vlines.append(" ".join(t[1:4]))
                verts.append([float(x) for x in t[1:4]])
            elif t[0] == "usemtl":
                cur = t[1]
            elif t[0] == "f":
                idx = [int(x.split("/")[0]) for x in t[1:]]
                if len(idx) != 3:
                    raise ValueError(f"{path}: only triangles expected, got a {len(idx)}-gon")
                faces.append([i - 1 if i > 0 else len(verts) + i for i in idx])
                mats.append(cur)
    return vlines, np.array(verts, np.float64), np.array(faces, np.int64), mats


def write_obj_gz(path, header_lines, vlines, faces):
    """Write the triangles ``faces`` (indices into ``vlines``) with only the vertices they use."""
    used = np.unique(faces)
    remap = np.full(len(vlines), -1, np.int64)
    remap[used] = np.arange(len(used))
    out = ["# " + h for h in header_lines]
    out += ["v " + vlines[i] for i in used]
    out += ["f %d %d %d" % tuple(r + 1) for r in remap[faces]]
    data = ("\n".join(out) + "\n").encode()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "wb") as raw, gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0,
                                                compresslevel=9) as gz:
        gz.write(data)
    return len(used), len(faces)


def face_normals(v, f):
    p = v[f]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, ln, out=np.zeros_like(n), where=ln > 0)


def components(v, f, decimals=3):
    """Connected components of triangles sharing a vertex position (rounded to ``decimals``)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    _, inv = np.unique(v.round(decimals), axis=0, return_inverse=True)
    fw = inv.ravel()[f]
    n = int(fw.max()) + 1
    rows = np.concatenate([fw[:, 0], fw[:, 1]])
    cols = np.concatenate([fw[:, 1], fw[:, 2]])
    g = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    tl = lab[fw[:, 0]]
    _, tl = np.unique(tl, return_inverse=True)
    k = int(tl.max()) + 1
    p = v[f]
    lo = np.full((k, 3), np.inf)
    hi = np.full((k, 3), -np.inf)
    for d in range(3):
        np.minimum.at(lo[:, d], tl, p[:, :, d].min(axis=1))
        np.maximum.at(hi[:, d], tl, p[:, :, d].max(axis=1))
    return tl, lo, hi


# --------------------------------------------------------------------------------------
# Sibenik


def quad_faces(centre, u, v, inward, base):
    """Vertices and two triangles of the rectangle centre +- u +- v, front side along ``inward``."""
    c, u, v = (np.asarray(a, np.float64) for a in (centre, u, v))
    if np.dot(np.cross(u, v), inward) < 0:
        u = -u
    pts = [c - u - v, c + u - v, c + u + v, c - u + v]
    return pts, [[base, base + 1, base + 2], [base, base + 2, base + 3]]


def sibenik_window_panes(v, f, mats):
    """One emissive quad per glazed window opening of the cathedral.

    The window openings are found from the lattices (material ``sprljci``) that close them
    on the outer face of the wall: connected components of that material with the
    triangle counts of the window grilles (360: the 12 clerestory windows of the nave, 150:
    the 16 windows of the dome's drum, 80: the 5 apse windows, 669: the 2 windows of the
    west facade's aisles).  Each lattice is planar; the pane is its bounding rectangle in
    that plane, shrunk by 2 % and moved 0.08 units (the model's units; the nave is 8 units
    wide) towards the interior, so that it sits inside the wall's window reveal, in front of
    the lattice, and emits into the building only.
    """
    sel = np.array([m == "sprljci" for m in mats])
    fs = f[sel]
    tl, lo, hi = components(v, fs, decimals=4)
    counts = np.bincount(tl)
    wanted = {360: "clerestory", 150: "dome", 80: "apse", 669: "west aisle"}
    dome_axis = None
    panes = []
    for i in np.argsort(lo[:, 0] + 100 * lo[:, 1] + 1e4 * lo[:, 2]):
        kind = wanted.get(int(counts[i]))
        if kind is None:
            continue
        pts = v[np.unique(fs[tl == i])]
        c = pts.mean(axis=0)
        # plane of the lattice: the smallest principal axis
        w, vec = np.linalg.eigh(np.cov((pts - c).T))
        n = vec[:, 0]
        n[np.abs(n) < 1e-9] = 0.0
        up = np.array([0.0, 1.0, 0.0])
        tangent = np.cross(up, n)
        tangent /= np.linalg.norm(tangent)
        half_u = 0.5 * np.ptp((pts - c) @ tangent) * 0.98
        half_v = 0.5 * np.ptp((pts - c) @ up) * 0.98
        mid = c + tangent * (((pts - c) @ tangent).max() + ((pts - c) @ tangent).min()) / 2 \
            + up * (((pts - c) @ up).max() + ((pts - c) @ up).min()) / 2
        # the interior side: towards the nave's axis (z = 0) for the side walls, towards the
        # dome's axis for the drum, towards +x for the west facade, towards -x in the apse
        if kind == "clerestory":
            inward = np.array([0.0, 0.0, -np.sign(mid[2])])
        elif kind == "west aisle":
            inward = np.array([1.0, 0.0, 0.0])
        else:
            if dome_axis is None:
                dome = [j for j in range(len(counts)) if counts[j] == 150]
                cc = np.array([0.5 * (lo[j] + hi[j]) for j in dome])
                dome_axis = cc.mean(axis=0)
            if kind == "dome":
                axis_pt = np.array([dome_axis[0], mid[1], dome_axis[2]])
            else:  # apse: its windows face the apse's centre on the nave's axis
                axis_pt = np.array([15.3, mid[1], 0.0])
            d = axis_pt - mid
            d[1] = 0.0
            inward = d / np.linalg.norm(d)
        if np.dot(n, inward) < 0:
            n = -n
        mid = mid + 0.08 * n
        panes.append((kind, mid, tangent * half_u, up * half_v, n))
    return panes


def build_sibenik(src, out):
    path = os.path.join(src, "sibenik", "sibenik_75k.obj.gz")
    vlines, v, f, mats = read_obj_gz(path)
    assert len(f) == 75284, len(f)
    by = defaultdict(list)
    for i, m in enumerate(mats):
        by[m].append(i)
    total = 0
    for m in sorted(by):
        idx = np.array(by[m])
        nv, nt = write_obj_gz(
            os.path.join(out, "meshes", f"{m}.obj.gz"),
            [f"Sibenik cathedral (Marko Dabrovic), material '{m}' of sibenik_75k.obj ({len(idx)} triangles);",
             "split by scenes/tools/make_paper_scenes.py (see ../scene.xml)"],
            vlines, f[idx])
        total += nt
        print(f"sibenik {m:20s} {nt:6d} triangles {nv:6d} vertices")
    assert total == 75284
    panes = sibenik_window_panes(v, f, mats)
    pts, tris = [], []
    for kind, c, u, w, n in panes:
        p, t = quad_faces(c, u, w, n, len(pts))
        pts += p
        tris += t
    lines = ["# Sibenik: emissive window panes, one quad per window opening (front side facing the interior);",
             "# made by scenes/tools/make_paper_scenes.py from the window lattices (material sprljci)"]
    lines += ["v %.5f %.5f %.5f" % tuple(p) for p in pts]
    lines += ["f %d %d %d" % (a + 1, b + 1, c + 1) for a, b, c in tris]
    with open(os.path.join(out, "meshes", "window_panes.obj.gz"), "wb") as raw, \
            gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0, compresslevel=9) as gz:
        gz.write(("\n".join(lines) + "\n").encode())
    kinds = defaultdict(int)
    for p in panes:
        kinds[p[0]] += 1
    area = sum(4 * np.linalg.norm(p[2]) * np.linalg.norm(p[3]) for p in panes)
    print(f"sibenik window panes: {dict(kinds)}, {len(tris)} triangles, total area {area:.3f}")


# --------------------------------------------------------------------------------------
# Conference


def conference_materials(v, f):
    """A material name per triangle of the geometry-only conference room.

    Rules, in order (units: the model's, 0.003 m each; y is up, the floor at y ~ 0, the
    ceiling at y = 650.3).  "Components" are sets of triangles connected through shared
    vertex positions; "horizontal" means |n_y| > 0.9 for the triangle's normal.

    1. ``table``: components whose bounding box lies between y = 160 and 185 and spans
       more than 300 units horizontally: the two halves of the conference table's top.
    2. ``table_base``: components lying under the table top (bounding box inside its
       footprint, below y = 170): the table's pedestals.
    3. ``chairs``: the remaining components at most 200 units high (y_max < 200) and at
       most 200 units across, but not smaller than 5 units: the chairs around the table
       and along the walls, and the few small stands beside them.
    4. ``floor``: horizontal triangles of the room's shell (the component with the largest
       bounding box) with the centroid below y = 10.
    5. ``ceiling``: horizontal triangles of any other component with the centroid above
       y = 640, and those of the shell.
    6. ``walls``: the rest of the shell.
    7. ``fittings``: everything else (doors, boards, blinds, frames, rails, and the
       338 tiny components, under 5 units across, that hold two thirds of the triangles).
    """
    tl, lo, hi = components(v, f)
    k = len(lo)
    ext = hi - lo
    horiz_ext = np.maximum(ext[:, 0], ext[:, 2])
    n = face_normals(v, f)
    cy = v[f][:, :, 1].mean(axis=1)
    horizontal = np.abs(n[:, 1]) > 0.9
    comp_kind = np.array(["fittings"] * k, dtype=object)
    table = (lo[:, 1] >= 160) & (hi[:, 1] <= 185) & (horiz_ext > 300)
    comp_kind[table] = "table"
    tlo = lo[table].min(axis=0)
    thi = hi[table].max(axis=0)
    base = (~table & (lo[:, 0] >= tlo[0]) & (hi[:, 0] <= thi[0]) & (lo[:, 2] >= tlo[2])
            & (hi[:, 2] <= thi[2]) & (hi[:, 1] <= 170))
    comp_kind[base] = "table_base"
    small = ext.max(axis=1) < 5
    chairs = ~table & ~base & ~small & (hi[:, 1] < 200) & (horiz_ext <= 200)
    comp_kind[chairs] = "chairs"
    shell = int(np.argmax(np.linalg.norm(ext, axis=1)))
    comp_kind[shell] = "shell"
    kind = comp_kind[tl].astype(object)
    in_shell = tl == shell
    kind[in_shell & horizontal & (cy < 10)] = "floor"
    kind[horizontal & (cy > 640) & ((kind == "fittings") | in_shell)] = "ceiling"
    kind[kind == "shell"] = "walls"
    return kind


def build_conference(src, out):
    path = os.path.join(src, "conference", "conference.obj.gz")
    vlines, v, f, _ = read_obj_gz(path)
    assert len(f) == 331179, len(f)
    kind = conference_materials(v, f)
    total = 0
    for m in sorted(set(kind)):
        idx = np.where(kind == m)[0]
        nv, nt = write_obj_gz(
            os.path.join(out, "meshes", f"{m}.obj.gz"),
            [f"Conference room (Anat Grynberg and Greg Ward), part '{m}' of conference.obj ({len(idx)} triangles);",
             "material assignment by scenes/tools/make_paper_scenes.py (see ../scene.xml)"],
            vlines, f[idx])
        total += nt
        print(f"conference {m:12s} {nt:7d} triangles {nv:7d} vertices")
    assert total == 331179


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--src", default="/work/shared/scenes", help="folder with sibenik/ and conference/")
    ap.add_argument("--only", choices=["sibenik", "conference"], default=None)
    a = ap.parse_args()
    if a.only in (None, "sibenik"):
        build_sibenik(a.src, os.path.join(SCENES, "sibenik"))
    if a.only in (None, "conference"):
        build_conference(a.src, os.path.join(SCENES, "conference"))


if __name__ == "__main__":
    main()
