#!/usr/bin/env python
"""RMSE of images against a ground truth, per pixel and in blocks.

    python scripts/truth_error.py TRUTH.exr IMAGE.exr [IMAGE.exr ...] [--block 16] [--box NAME=X0:X1,Y0:Y1 ...]

Prints, for each image, its mean over the truth's, the RMSE over every pixel and channel,
and the RMSE of the means of ``--block`` x ``--block`` pixel blocks (the error that
anti-aliasing and noise leave out: bias in the large), each also as a fraction of the
truth's mean; with ``--box`` also the image's mean over the truth's in each named pixel box
(columns X0 .. X1 - 1, rows Y0 .. Y1 - 1; repeatable).  The truth is typically
``scripts/groundtruth.py``'s.
"""

from __future__ import annotations

import argparse

import numpy as np

import aic_cl


def errors(image: np.ndarray, truth: np.ndarray, block: int = 16) -> dict:
    """``{"mean_ratio", "rmse", "block_rmse"}`` of ``image`` against ``truth`` (H, W, 3)."""
    a, t = image[..., :3].astype(np.float64), truth[..., :3].astype(np.float64)
    if a.shape != t.shape:
        raise SystemExit(f"truth_error: image {a.shape[:2]} and truth {t.shape[:2]} differ in size")
    d = a - t
    h, w = (d.shape[0] // block) * block, (d.shape[1] // block) * block
    b = d[:h, :w].reshape(h // block, block, w // block, block, 3).mean(axis=(1, 3))
    return {"mean_ratio": a.mean() / t.mean(), "rmse": float(np.sqrt((d ** 2).mean())),
            "block_rmse": float(np.sqrt((b ** 2).mean()))}


def box_ratio(image: np.ndarray, truth: np.ndarray, box: tuple) -> float:
    """The mean of ``image`` over the truth's in pixel box ``(x0, x1, y0, y1)``."""
    x0, x1, y0, y1 = box
    return float(image[y0:y1, x0:x1, :3].astype(np.float64).mean() / truth[y0:y1, x0:x1, :3].astype(np.float64).mean())


def _box(text: str):
    try:
        name, rest = text.split("=")
        xs, ys = rest.split(",")
        x0, x1 = (int(v) for v in xs.split(":"))
        y0, y1 = (int(v) for v in ys.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not NAME=X0:X1,Y0:Y1") from None
    if not (0 <= x0 < x1 and 0 <= y0 < y1):
        raise argparse.ArgumentTypeError(f"{text!r}: the box is empty")
    return name, (x0, x1, y0, y1)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="truth_error", description=__doc__.split("\n\n")[0])
    p.add_argument("truth")
    p.add_argument("images", nargs="+")
    p.add_argument("--block", type=int, default=16)
    p.add_argument("--box", type=_box, action="append", default=[], metavar="NAME=X0:X1,Y0:Y1",
                   help="also the mean over the truth's in this pixel box (repeatable)")
    args = p.parse_args(argv)
    truth = aic_cl.read_image(args.truth)
    m = float(truth[..., :3].mean())
    for path in args.images:
        img = aic_cl.read_image(path)
        e = errors(img, truth, args.block)
        print(f"{path}: mean {e['mean_ratio']:.3f} x truth, RMSE {e['rmse']:.4f} ({e['rmse'] / m:.3f} of the mean), "
              f"{args.block}x{args.block} blocks {e['block_rmse']:.4f} ({e['block_rmse'] / m:.3f})"
              + "".join(f", {name} {box_ratio(img, truth, b):.3f}" for name, b in args.box))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
