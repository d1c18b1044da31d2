"""Images in and out: OpenImageIO for EXR/PNG, sRGB previews, the JSON sidecar.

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

__all__ = ["write_image", "read_image", "srgb_encode", "write_outputs", "output_paths", "atomic_path",
           "cache_points_picture", "write_srgb_png"]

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
