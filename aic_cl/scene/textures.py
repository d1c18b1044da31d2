"""Bitmap textures: images read through :mod:`aic_cl.imageio`, kept in a small cache."""

from __future__ import annotations

import os

import numpy as np

from ..errors import SceneError
from ..imageio import ImageReadError, read_linear
from .types import Texture

__all__ = ["load_texture"]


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
