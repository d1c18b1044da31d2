"""Image files in: the one OpenImageIO read and the one sRGB decode.

Every image the package reads (``aic_cl.read_image``, bitmap textures, environment maps)
goes through :func:`read_linear`.  Integer images (8/16-bit PNG, JPEG, TIFF) are taken to
be sRGB-encoded and decoded with :func:`srgb_decode` unless ``raw``; float images (EXR,
HDR) are linear as stored.
"""

from __future__ import annotations

import os

import numpy as np
import OpenImageIO as oiio

from .errors import AicError

__all__ = ["ImageReadError", "read_linear", "srgb_decode"]


class ImageReadError(AicError):
    """OpenImageIO cannot read ``path``; ``reason`` is its message."""

    def __init__(self, path: str, reason: str):
        super().__init__(f"{path}: cannot read image ({reason})")
        self.path = path
        self.reason = reason


def srgb_decode(encoded: np.ndarray) -> np.ndarray:
    """sRGB-encoded values -> linear (the sRGB EOTF), computed and returned in float64."""
    c = np.asarray(encoded, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def read_linear(path: str, *, raw: bool = False) -> np.ndarray:
    """Every channel of the image at ``path`` as (H, W, C) float32.

    Integer formats are decoded from sRGB (in float64, then rounded to float32) unless
    ``raw``; float formats are returned as stored.  Raises :class:`ImageReadError`.
    """
    if not os.path.isfile(path):
        raise ImageReadError(path, "no such file" if not os.path.exists(path) else "not a file")
    buf = oiio.ImageBuf(path)
    if buf.has_error:
        raise ImageReadError(path, buf.geterror())
    spec = buf.spec()
    px = buf.get_pixels(oiio.FLOAT)
    if px is None or buf.has_error:
        raise ImageReadError(path, buf.geterror())
    px = np.asarray(px, np.float32).reshape(spec.height, spec.width, spec.nchannels)
    if raw or spec.format.basetype in (oiio.FLOAT, oiio.HALF, oiio.DOUBLE):
        return px
    return srgb_decode(px).astype(np.float32)
