"""Images in and out: OpenImageIO for EXR/PNG, sRGB previews, the JSON sidecar; the pixel
filters and the film that splats filtered samples into pixels.

Images are read through :mod:`aic_cl.imageio`.  Every file is first written under a
temporary name in the same folder and then renamed, so an interrupted or failed write
never leaves a half-written output behind.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile

import numpy as np
import OpenImageIO as oiio

from .errors import AicError
from .imageio import read_linear

__all__ = ["PixelFilter", "pixel_filter", "Film", "PIXEL_FILTERS", "write_image", "read_image", "srgb_encode", "write_outputs", "output_paths", "atomic_path",
           "cache_points_picture", "write_srgb_png"]

#: pixel filters, Mitsuba 3's ``rfilter`` plugins, and their default parameter (the tent's
#: radius, the gaussian's standard deviation; the box has none, its radius is half a pixel)
PIXEL_FILTERS = {"box": None, "tent": 1.0, "gaussian": 0.5}


class PixelFilter:
    """A separable pixel (reconstruction) filter as Mitsuba 3 defines it (``src/rfilters``).

    ``box``: 1 for |x| < 0.5, else 0 (radius 0.5); ``tent``: max(0, 1 - |x| / r), radius r
    (default 1); ``gaussian``: max(0, exp(-x^2 / (2 s^2)) - exp(-(4 s)^2 / (2 s^2))), radius
    4 s (default s = 0.5).  x is in pixels; a sample at film position (u, v) weighs
    ``eval(x_c - u) * eval(y_c - v)`` in the pixel whose centre is (x_c, y_c).
    """

    def __init__(self, name: str = "gaussian", param: float | None = None):
        if name not in PIXEL_FILTERS:
            raise ValueError(f"pixel filter {name!r} is not one of {', '.join(PIXEL_FILTERS)}")
        if name == "box":
            param = None
        elif param is None:
            param = PIXEL_FILTERS[name]
        elif not (np.isfinite(param) and param > 0):
            raise ValueError(f"pixel filter {name}: parameter {param!r} must be positive")
        self.name, self.param = name, None if param is None else float(param)
        self.radius = 0.5 if name == "box" else (self.param if name == "tent" else 4.0 * self.param)

    def __repr__(self):
        return f"PixelFilter({self.name!r}, radius={self.radius:g})"

    def eval(self, x: np.ndarray) -> np.ndarray:
        """The 1-D filter at offsets ``x`` (pixels), float64."""
        x = np.abs(np.asarray(x, np.float64))
        if self.name == "box":
            return (x < 0.5).astype(np.float64)
        if self.name == "tent":
            return np.maximum(0.0, 1.0 - x / self.radius)
        a = -1.0 / (2.0 * self.param ** 2)
        return np.maximum(0.0, np.exp(a * x * x) - np.exp(a * self.radius ** 2))


def pixel_filter(setting: str, camera) -> PixelFilter | None:
    """The filter a render uses: None for ``"centre"`` (one ray through each pixel centre),
    the camera's ``rfilter`` for ``"scene"``, else the named filter with its default parameter."""
    if setting == "centre":
        return None
    if setting == "scene":
        return PixelFilter(camera.rfilter, camera.rfilter_param)
    return PixelFilter(setting)


class Film:
    """Mitsuba's film: every sample splats into the pixels its filter covers, and a pixel is
    the weighted sum of its samples over the sum of their weights.

    ``splat(pos, values)``: samples at film positions ``pos`` (n, 2) (x right, y down, in
    pixels; pixel (i, j) covers [i, i + 1) x [j, j + 1)) with RGB ``values`` (n, 3).
    ``image()``: the (H, W, 3) float32 image (0 where no weight fell).  Sums are float64.
    """

    def __init__(self, width: int, height: int, filt: PixelFilter):
        self.width, self.height, self.filter = int(width), int(height), filt
        self.value = np.zeros((self.height * self.width, 3), np.float64)
        self.weight = np.zeros(self.height * self.width, np.float64)

    def __repr__(self):
        return f"Film({self.width}x{self.height}, {self.filter!r})"

    def splat(self, pos: np.ndarray, values: np.ndarray) -> None:
        pos = np.asarray(pos, np.float64)
        values = np.asarray(values, np.float64)
        r = self.filter.radius
        # every pixel centre within the radius: offsets of the first one and a span per axis
        span = int(np.ceil(2 * r)) + 1
        x0 = np.floor(pos[:, 0] - r - 0.5).astype(np.int64) + 1
        y0 = np.floor(pos[:, 1] - r - 0.5).astype(np.int64) + 1
        for dy in range(span):
            y = y0 + dy
            wy = self.filter.eval(y + 0.5 - pos[:, 1])
            oky = (y >= 0) & (y < self.height) & (wy > 0)
            for dx in range(span):
                x = x0 + dx
                w = wy * self.filter.eval(x + 0.5 - pos[:, 0])
                ok = oky & (x >= 0) & (x < self.width) & (w > 0)
                pix, wk = (y * self.width + x)[ok], w[ok]
                size = self.weight.size
                self.weight += np.bincount(pix, wk, minlength=size)
                for c in range(3):
                    self.value[:, c] += np.bincount(pix, values[ok, c] * wk, minlength=size)

    def image(self) -> np.ndarray:
        w = self.weight
        out = self.value / np.where(w > 0, w, 1.0)[:, None]
        return out.reshape(self.height, self.width, 3).astype(np.float32)


#: colours of the cache-point picture: initial cache points, inserted cache points (sRGB)
INITIAL_COLOUR = (1.0, 0.15, 0.1)
INSERTED_COLOUR = (0.1, 0.9, 1.0)


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """Linear RGB -> sRGB-encoded values in [0, 1] (clipped; NaN -> 0)."""
    x = np.clip(np.nan_to_num(np.asarray(linear, np.float64), nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def _file_mode() -> int:
    """The mode a new file gets from the umask (mkstemp's temporaries are 0600)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


_MODE = _file_mode()


def _temp_beside(path: str) -> str:
    """A new empty temporary file in ``path``'s folder, with its extension (OpenImageIO picks
    the format by extension)."""
    folder, base = os.path.split(os.path.abspath(path))
    stem, ext = os.path.splitext(base)
    fd, tmp = tempfile.mkstemp(prefix=f".{stem}.", suffix=ext, dir=folder)
    os.close(fd)
    return tmp


def _srgb8(linear: np.ndarray) -> np.ndarray:
    """Linear RGB -> 8-bit sRGB."""
    return np.round(srgb_encode(linear) * 255).astype(np.uint8)


@contextlib.contextmanager
def atomic_path(path: str):
    """Yield a temporary path beside ``path`` (same extension); rename it to ``path`` on success."""
    tmp = _temp_beside(path)
    try:
        yield tmp
        os.chmod(tmp, _MODE)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _write_oiio(path: str, data: np.ndarray, fmt: str):
    h, w, c = data.shape
    out = oiio.ImageOutput.create(path)
    if out is None:
        raise AicError(f"{path}: OpenImageIO cannot write this format ({oiio.geterror()})")
    spec = oiio.ImageSpec(w, h, c, fmt)
    if not out.open(path, spec):
        raise AicError(f"{path}: cannot open for writing ({out.geterror()})")
    ok = out.write_image(np.ascontiguousarray(data))
    out.close()
    if not ok:
        raise AicError(f"{path}: write failed ({out.geterror()})")


def write_image(path: str, image: np.ndarray) -> None:
    """Write an (H, W, 3) linear image: float32 for ``.exr`` / ``.hdr``, sRGB 8-bit for ``.png`` / ``.jpg``."""
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] not in (1, 3, 4):
        raise ValueError(f"image must be (H, W, 3), got {img.shape}")
    ext = os.path.splitext(path)[1].lower()
    with atomic_path(path) as tmp:
        if ext in (".exr", ".hdr", ".tif", ".tiff", ".pfm"):
            _write_oiio(tmp, img.astype(np.float32), "float")
        elif ext in (".png", ".jpg", ".jpeg"):
            _write_oiio(tmp, _srgb8(img), "uint8")
        else:
            raise AicError(f"{path}: unknown image extension {ext!r} (use .exr or .png)")


def read_image(path: str) -> np.ndarray:
    """Read an image as (H, W, C) float32 (linear for EXR; integer files are decoded from sRGB)."""
    return read_linear(path)


def output_paths(out: str) -> dict:
    """The three outputs of a render named ``out`` (``OUT.exr``): exr, png preview, json sidecar."""
    stem, ext = os.path.splitext(out)
    if ext.lower() != ".exr":
        raise AicError(f"output {out!r}: the output name must end in .exr (the PNG and JSON are written beside it)")
    return {"exr": out, "png": stem + ".png", "json": stem + ".json"}


def write_outputs(out: str, image: np.ndarray, stats: dict) -> dict:
    """Write ``OUT.exr``, ``OUT.png`` and ``OUT.json``; all three or none (temporary names, then renames)."""
    paths = output_paths(out)
    tmps = {}
    try:
        for key, path in paths.items():
            tmps[key] = _temp_beside(path)
        _write_oiio(tmps["exr"], np.asarray(image, np.float32), "float")
        _write_oiio(tmps["png"], _srgb8(image), "uint8")
        with open(tmps["json"], "w", encoding="utf-8") as fh:
            json.dump(stats, fh, indent=2, sort_keys=True)
            fh.write("\n")
        for key, path in paths.items():
            os.chmod(tmps[key], _MODE)
            os.replace(tmps.pop(key), path)
    finally:
        for tmp in tmps.values():
            with contextlib.suppress(OSError):
                os.unlink(tmp)
    return paths


def cache_points_picture(image: np.ndarray, pixels: np.ndarray, inserted: np.ndarray, radius: int = 1) -> np.ndarray:
    """The image (sRGB preview, dimmed) with a dot at each cache point's pixel, as the
    paper's Fig. 3: initial cache points in red, inserted ones in cyan.  Returns (H, W, 3) sRGB
    values in [0, 1] (write them with :func:`write_srgb_png`)."""
    h, w = image.shape[:2]
    pic = 0.6 * srgb_encode(image)
    py, px = np.divmod(np.asarray(pixels, np.int64), w)
    for flag, colour in ((False, INITIAL_COLOUR), (True, INSERTED_COLOUR)):
        sel = np.asarray(inserted, bool) == flag
        for dy in range(-radius, radius + 1):
            for dx in range(-radius, radius + 1):
                y, x = np.clip(py[sel] + dy, 0, h - 1), np.clip(px[sel] + dx, 0, w - 1)
                pic[y, x] = colour
    return pic


def write_srgb_png(path: str, srgb: np.ndarray) -> None:
    """Write sRGB-encoded values in [0, 1] as an 8-bit PNG (temporary name, then rename)."""
    with atomic_path(path) as tmp:
        _write_oiio(tmp, np.round(np.clip(srgb, 0, 1) * 255).astype(np.uint8), "uint8")
