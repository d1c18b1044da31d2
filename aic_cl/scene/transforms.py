"""``to_world`` transforms: 4x4 float64 matrices, built the way Mitsuba builds them.

Inside ``<transform name="to_world">`` (or 0.x ``toWorld``) the operations are applied in
document order and every new operation *left*-multiplies the matrix so far
(``M = op @ M``), so the first listed operation is applied to the object first.

Supported operations (tag names are matched case-insensitively, so 0.x ``lookAt`` works):

* ``<translate x= y= z=/>`` (missing components 0) or ``<translate value="x y z"/>``
* ``<scale value="s"/>``, ``<scale value="sx sy sz"/>`` or ``<scale x= y= z=/>`` (missing 1)
* ``<rotate x= y= z= angle=/>`` or ``<rotate value="ax ay az" angle=/>``: right-handed
  (counter-clockwise looking down the axis) rotation by ``angle`` degrees about the
  normalised axis, as Mitsuba's ``Transform4f::rotate``
* ``<matrix value="16 numbers, row-major"/>`` (or 9 numbers: a 3x3 linear part)
* ``<lookat origin= target= up=/>``: Mitsuba's ``look_at``: ``dir = normalize(target - origin)``,
  ``left = normalize(cross(up, dir))``, ``new_up = cross(dir, left)``, columns
  ``[left, new_up, dir, origin]``.  So camera-local +x is image *left*, +y up, +z forward.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

__all__ = [
    "translate",
    "scale",
    "rotate",
    "look_at",
    "matrix_from_values",
    "transform_points",
    "transform_normals",
    "parse_floats",
]


def parse_floats(text: str) -> list[float]:
    """Numbers separated by commas and/or whitespace.  Raises ValueError on junk."""
    parts = text.replace(",", " ").split()
    return [float(p) for p in parts]


def translate(v: Sequence[float]) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = np.asarray(v, np.float64).reshape(3)
    return m


def scale(v: Sequence[float]) -> np.ndarray:
    v = np.asarray(v, np.float64).reshape(-1)
    if v.size == 1:
        v = np.repeat(v, 3)
    return np.diag([v[0], v[1], v[2], 1.0])


def rotate(axis: Sequence[float], angle_deg: float) -> np.ndarray:
    a = np.asarray(axis, np.float64).reshape(3)
    n = np.linalg.norm(a)
    if not n > 0:
        raise ValueError("rotation axis must be non-zero")
    a = a / n
    t = math.radians(angle_deg)
    c, s = math.cos(t), math.sin(t)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    r = c * np.eye(3) + s * k + (1 - c) * np.outer(a, a)
    m = np.eye(4)
    m[:3, :3] = r
    return m


def look_at(origin, target, up) -> np.ndarray:
    o = np.asarray(origin, np.float64).reshape(3)
    t = np.asarray(target, np.float64).reshape(3)
    u = np.asarray(up, np.float64).reshape(3)
    d = t - o
    dn = np.linalg.norm(d)
    if not dn > 0:
        raise ValueError("lookat: origin and target coincide")
    d = d / dn
    left = np.cross(u, d)
    ln = np.linalg.norm(left)
    if not ln > 1e-12:
        raise ValueError("lookat: 'up' is parallel to the viewing direction")
    left = left / ln
    new_up = np.cross(d, left)
    m = np.eye(4)
    m[:3, 0] = left
    m[:3, 1] = new_up
    m[:3, 2] = d
    m[:3, 3] = o
    return m


def matrix_from_values(vals: Sequence[float]) -> np.ndarray:
    v = np.asarray(vals, np.float64).reshape(-1)
    if v.size == 16:
        return v.reshape(4, 4).copy()
    if v.size == 9:
        m = np.eye(4)
        m[:3, :3] = v.reshape(3, 3)
        return m
    raise ValueError(f"matrix needs 16 (or 9) numbers, got {v.size}")


def transform_points(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Apply the affine 4x4 ``m`` to points (n, 3) (projective part ignored unless non-trivial)."""
    p = np.asarray(p, np.float64)
    out = p @ m[:3, :3].T + m[:3, 3]
    w = m[3]
    if not np.allclose(w, [0, 0, 0, 1]):
        h = p @ w[:3] + w[3]
        out = out / h[:, None]
    return out


def transform_normals(m: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Normals (n, 3) by the inverse transpose of the linear part, renormalised."""
    lin = m[:3, :3]
    try:
        it = np.linalg.inv(lin).T
    except np.linalg.LinAlgError:
        # singular (zero-scale) transform: use the cofactor matrix, which is the inverse
        # transpose up to a scale factor and still defined
        it = np.stack(
            [np.cross(lin[:, 1], lin[:, 2]), np.cross(lin[:, 2], lin[:, 0]), np.cross(lin[:, 0], lin[:, 1])],
            axis=1,
        )
    out = np.asarray(n, np.float64) @ it.T
    ln = np.linalg.norm(out, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(ln > 0, out / np.where(ln > 0, ln, 1), 0.0)
    return out


def parse_transform_ops(
    ops: Sequence[tuple[str, Callable[[str, str | None], str | None]]],
    fail: Callable[[int, str], None],
) -> np.ndarray:
    """Compose the operations of one ``<transform>``.

    ``ops`` is a list of ``(tag, get)`` where ``get(attr, default)`` returns the (already
    ``$``-substituted) attribute string or ``default``; ``fail(i, message)`` raises for the
    i-th operation.
    """
    m = np.eye(4)
    for i, (tag, get) in enumerate(ops):
        t = tag.lower()

        def vec(name, default):
            s = get(name, None)
            if s is None:
                return None
            try:
                v = parse_floats(s)
            except ValueError:
                fail(i, f"attribute {name}={s!r} is not a list of numbers")
            return v

        def comp(default):
            vals = []
            for c in "xyz":
                s = get(c, None)
                if s is None:
                    vals.append(default)
                    continue
                try:
                    vals.append(float(s))
                except ValueError:
                    fail(i, f"attribute {c}={s!r} is not a number")
            return vals

        def value_or_comp(default, counts):
            """``value="..."`` with one of ``counts`` numbers, else the x/y/z attributes."""
            v = vec("value", None)
            if v is None:
                return comp(default)
            if len(v) not in counts:
                fail(i, f"value needs {' or '.join(map(str, counts))} numbers, got {len(v)}")
            return v

        try:
            if t == "translate":
                op = translate(value_or_comp(0.0, (3,)))
            elif t == "scale":
                op = scale(value_or_comp(1.0, (1, 3)))
            elif t == "rotate":
                v = value_or_comp(0.0, (3,))
                a = get("angle", None)
                if a is None:
                    fail(i, "missing attribute 'angle'")
                try:
                    ang = float(a)
                except ValueError:
                    fail(i, f"angle={a!r} is not a number")
                op = rotate(v, ang)
            elif t == "matrix":
                v = vec("value", None)
                if v is None:
                    fail(i, "missing attribute 'value'")
                op = matrix_from_values(v)
            elif t == "lookat":
                o = vec("origin", None)
                tg = vec("target", None)
                up = vec("up", None)
                if o is None or tg is None:
                    fail(i, "needs 'origin' and 'target'")
                if up is None:
                    # Mitsuba picks an arbitrary up vector orthogonal to the direction
                    d = np.asarray(tg, float) - np.asarray(o, float)
                    up = [0.0, 1.0, 0.0] if abs(d[1]) < 0.999 * (np.linalg.norm(d) + 1e-300) else [0.0, 0.0, 1.0]
                for name, val in (("origin", o), ("target", tg), ("up", up)):
                    if len(val) != 3:
                        fail(i, f"{name} needs 3 numbers, got {len(val)}")
                op = look_at(o, tg, up)
            else:
                fail(i, f"unknown transform operation <{tag}>")
        except ValueError as e:
            fail(i, str(e))
        if not np.all(np.isfinite(op)):
            fail(i, "gives a non-finite matrix")
        m = op @ m
    return m
