"""Importance sampling of an environment light by its luminance (light tracing's directions).

The distribution is piecewise constant over the cells of the map's bilinear texel grid
(:class:`aic_cl.scene.EnvironmentLight`): cell ``(k, i)`` spans the rows ``k, k + 1`` and the
columns ``i, i + 1`` (wrapping), i.e. ``theta in [k, k + 1] pi / (H - 1)`` and
``phi in [(i + 1/2), (i + 3/2)] 2 pi / W``.  A cell's probability is proportional to the
mean luminance of its four corner texels times its solid angle
``(2 pi / W) (cos theta_k - cos theta_k+1)`` (the exact integral of the sin(theta) Jacobian);
within a cell directions are uniform in solid angle (phi and cos(theta) uniform).  The
bilinear radiance is positive only in cells with a positive corner, so every direction
that carries light has a positive pdf.  The constant emitter is the uniform case, pdf
``1 / (4 pi)``.  pdfs are per unit solid angle.
"""

from __future__ import annotations

import math

import numpy as np

from .contrib import LUMINANCE
from .scene import EnvironmentLight

__all__ = ["EnvSampler"]


class EnvSampler:
    """Directions towards an :class:`EnvironmentLight`, drawn in proportion to its luminance."""

    def __init__(self, env: EnvironmentLight):
        self.env = env
        if env.constant:
            self.cell_p = np.ones(1)
            self.power_integral = 4 * math.pi * float(env.radiance @ LUMINANCE)
            return
        img = env.image.astype(np.float64)
        h, w = img.shape[:2]
        self.h, self.w = h, w
        y = img @ LUMINANCE                                   # (H, W) texel luminance
        corners = 0.25 * (y[:-1] + y[1:] + np.roll(y[:-1], -1, axis=1) + np.roll(y[1:], -1, axis=1))
        theta = np.arange(h) * math.pi / (h - 1)
        self.cos_edges = np.cos(theta)                        # (H,) row k at theta_k
        self.cell_omega = (2 * math.pi / w) * (self.cos_edges[:-1] - self.cos_edges[1:])  # (H-1,)
        mass = corners * self.cell_omega[:, None]             # (H-1, W)
        total = float(mass.sum())
        self.power_integral = total                           # ~ integral of Y(L) over the sphere
        self.cell_p = (mass / total).ravel() if total > 0 else np.full(mass.size, 1.0 / mass.size)
        self.cdf = np.cumsum(self.cell_p)
        self.cdf[-1] = 1.0

    def __repr__(self):
        return f"EnvSampler({self.env!r}, cells={self.cell_p.size})"

    def sample(self, u: np.ndarray):
        """Directions (n, 3) towards the light and their pdfs (n,) from uniforms ``u`` (n, 3)."""
        u = np.asarray(u, np.float64)
        if self.env.constant:
            z = 1 - 2 * u[:, 0]
            r = np.sqrt(np.maximum(0.0, 1 - z * z))
            phi = 2 * math.pi * u[:, 1]
            d = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
            return d, np.full(len(u), 1 / (4 * math.pi))
        c = np.minimum(np.searchsorted(self.cdf, u[:, 0], side="right"), self.cell_p.size - 1)
        k, i = np.divmod(c, self.w)
        cos_t = self.cos_edges[k] + u[:, 1] * (self.cos_edges[k + 1] - self.cos_edges[k])
        phi = (i + 0.5 + u[:, 2]) * (2 * math.pi / self.w)
        sin_t = np.sqrt(np.maximum(0.0, 1 - cos_t * cos_t))
        local = np.stack([sin_t * np.sin(phi), cos_t, -sin_t * np.cos(phi)], axis=1)
        pdf = self.cell_p[c] / self.cell_omega[k]
        return self.env.to_world_dirs(local), pdf

    def cell_of(self, w: np.ndarray) -> np.ndarray:
        """Flat cell index (n,) of world directions ``w`` (n, 3)."""
        v = self.env.to_local(np.asarray(w, np.float64).reshape(-1, 3))
        u = np.mod(np.arctan2(v[:, 0], -v[:, 2]) / (2 * math.pi), 1.0)
        t = np.arccos(np.clip(v[:, 1], -1.0, 1.0)) / math.pi
        i = np.floor(u * self.w - 0.5).astype(np.int64) % self.w
        k = np.minimum(np.floor(t * (self.h - 1)).astype(np.int64), self.h - 2)
        return k * self.w + i

    def pdf(self, w: np.ndarray) -> np.ndarray:
        """pdf per unit solid angle (n,) of world directions ``w`` (n, 3)."""
        w = np.asarray(w, np.float64).reshape(-1, 3)
        if self.env.constant:
            return np.full(len(w), 1 / (4 * math.pi))
        c = self.cell_of(w)
        return self.cell_p[c] / self.cell_omega[c // self.w]
