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
           "cache_points_picture", "write_srgb_png", "crop", "upscale_nearest", "outline_boxes", "false_colour",
           "write_error_image", "write_crop_sheet", "ERROR_COLOURMAP", "BOX_COLOURS"]

#: colours of the cache-point picture: initial records, inserted records (sRGB)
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
    paper's Fig. 3: initial records in red, inserted ones in cyan.  Returns (H, W, 3) sRGB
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


# --- comparison pictures: crops, outlines, false-colour error images (matplotlib, Agg) ---

#: colour map of the false-colour error images (perceptually uniform: dark = small error)
ERROR_COLOURMAP = "inferno"
#: outline colours of close-up regions, in order (sRGB): red, blue, then more
BOX_COLOURS = ((0.9, 0.1, 0.1), (0.15, 0.35, 1.0), (0.1, 0.8, 0.2), (1.0, 0.8, 0.1), (0.8, 0.2, 0.9))


def crop(image: np.ndarray, box) -> np.ndarray:
    """The region ``box = (x, y, w, h)`` (pixels, x to the right, y down from the top-left
    corner) of an (H, W, ...) image; a ``ValueError`` when it leaves the image or is empty."""
    x, y, w, h = (int(v) for v in box)
    ih, iw = np.asarray(image).shape[:2]
    if w < 1 or h < 1 or x < 0 or y < 0 or x + w > iw or y + h > ih:
        raise ValueError(f"crop {x},{y},{w},{h} does not lie inside the {iw}x{ih} image")
    return np.asarray(image)[y:y + h, x:x + w]


def upscale_nearest(image: np.ndarray, factor: int) -> np.ndarray:
    """Each pixel repeated ``factor`` x ``factor`` times (close-ups stay sharp)."""
    f = max(1, int(factor))
    return np.repeat(np.repeat(np.asarray(image), f, axis=0), f, axis=1)


def outline_boxes(srgb: np.ndarray, boxes, colours=BOX_COLOURS, thickness: int = 1) -> np.ndarray:
    """A copy of the sRGB picture (H, W, 3) with each ``(x, y, w, h)`` box outlined, the
    i-th in ``colours[i % len(colours)]`` (as the paper's figs. 4-6 mark their close-ups)."""
    pic = np.array(srgb, np.float64, copy=True)
    ih, iw = pic.shape[:2]
    t = max(1, int(thickness))
    for i, (x, y, w, h) in enumerate(boxes):
        c = colours[i % len(colours)]
        x0, y0 = max(0, int(x) - t), max(0, int(y) - t)
        x1, y1 = min(iw, int(x) + int(w) + t), min(ih, int(y) + int(h) + t)
        pic[y0:min(y0 + t, y1), x0:x1] = c
        pic[max(y1 - t, y0):y1, x0:x1] = c
        pic[y0:y1, x0:min(x0 + t, x1)] = c
        pic[y0:y1, max(x1 - t, x0):x1] = c
    return pic


def false_colour(values: np.ndarray, vmax: float, cmap: str = ERROR_COLOURMAP) -> np.ndarray:
    """(H, W) values -> (H, W, 3) sRGB colours in [0, 1] on the scale [0, vmax] (clipped)."""
    from matplotlib import colormaps

    v = np.nan_to_num(np.asarray(values, np.float64), nan=0.0, posinf=vmax, neginf=0.0)
    scale = vmax if vmax > 0 else 1.0
    return np.asarray(colormaps[cmap](np.clip(v / scale, 0.0, 1.0)))[..., :3]


def _save_figure(fig, path: str) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=os.path.splitext(path)[1].lstrip(".").lower() or "png")


def _figure(width_in: float, height_in: float, dpi: float):
    from matplotlib.figure import Figure  # the object API: no pyplot, no global backend (Agg)

    return Figure(figsize=(width_in, height_in), dpi=dpi)


def write_error_image(path: str, values: np.ndarray, vmax: float, title: str | None = None,
                      label: str = "per-pixel RMSE", cmap: str = ERROR_COLOURMAP) -> None:
    """A false-colour picture of the (H, W) ``values`` with a colour bar (the paper's
    figs. 7-9), on the fixed scale [0, vmax] so that pictures of several methods compare;
    values above ``vmax`` show in the top colour.  PNG, written under a temporary name."""
    v = np.asarray(values, np.float64)
    h, w = v.shape
    img_w = 4.0
    img_h = img_w * h / w
    dpi = max(100.0, w / img_w)  # at least one figure pixel per image pixel
    fig = _figure(img_w + 1.3, img_h + (0.45 if title else 0.15), dpi)
    ax = fig.add_axes((0.02, 0.02, img_w / (img_w + 1.3) - 0.02, img_h / (img_h + (0.45 if title else 0.15))))
    im = ax.imshow(v, cmap=cmap, vmin=0.0, vmax=vmax if vmax > 0 else 1.0, interpolation="nearest")
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=10)
    cax = fig.add_axes((img_w / (img_w + 1.3) + 0.02, 0.06, 0.04, 0.86 * img_h / (img_h + (0.45 if title else 0.15))))
    bar = fig.colorbar(im, cax=cax, extend="max")
    bar.set_label(label, fontsize=8)
    bar.ax.tick_params(labelsize=7)
    _save_figure(fig, path)


def write_crop_sheet(path: str, columns: list[str], rows: list[tuple[str, list[np.ndarray]]],
                     row_colours=BOX_COLOURS) -> None:
    """Close-ups side by side: one row per region (``(label, [sRGB tile per column])``),
    one column per image (``columns``: their titles, e.g. the reference then each method).
    Each row's label is drawn in the colour that outlines its region on the overview."""
    n_rows, n_cols = len(rows), len(columns)
    if n_rows == 0 or n_cols == 0:
        raise ValueError("write_crop_sheet needs at least one row and one column")
    cell = 2.0
    fig = _figure(cell * n_cols + 0.4, cell * n_rows + 0.35, 150)
    for r, (label, tiles) in enumerate(rows):
        if len(tiles) != n_cols:
            raise ValueError(f"crop row {label!r} has {len(tiles)} tiles for {n_cols} columns")
        for c, tile in enumerate(tiles):
            ax = fig.add_axes(((0.4 + c * cell + 0.05) / (cell * n_cols + 0.4),
                               (cell * (n_rows - 1 - r) + 0.05) / (cell * n_rows + 0.35),
                               (cell - 0.1) / (cell * n_cols + 0.4), (cell - 0.1) / (cell * n_rows + 0.35)))
            ax.imshow(np.clip(tile, 0, 1), interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            colour = row_colours[r % len(row_colours)]
            for side in ax.spines.values():
                side.set_edgecolor(colour)
                side.set_linewidth(1.5)
            if r == 0:
                ax.set_title(columns[c], fontsize=9)
        fig.text(0.2 / (cell * n_cols + 0.4), (cell * (n_rows - 0.5 - r)) / (cell * n_rows + 0.35), label,
                 rotation=90, ha="center", va="center", fontsize=8, color=row_colours[r % len(row_colours)])
    _save_figure(fig, path)
