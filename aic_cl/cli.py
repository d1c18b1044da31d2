"""Command-line tools: ``aic-render`` (also ``python -m aic_cl``).

Argument parsing and checks only; the work is done by the public API.  A mistake in
the input prints one line ``aic-render: error: ...`` and exits with status 2, before
any rendering and without leaving an output file behind.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

from . import __version__
from .errors import AicError

__all__ = ["render_main", "build_parser"]


def _param(text: str):
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"--set expects name=value, got {text!r}")
    return name.strip(), value.strip()


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors: same shape, status 2, no usage dump
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    from .methods import method_names

    p = _Parser(prog="aic-render", description="Render a scene with many VPLs (adaptive importance caching).")
    p.add_argument("scene", nargs="?", default=None,
                   help="scene file (Mitsuba XML subset, or an OBJ/PLY/GLB mesh); default: the bundled Cornell box")
    p.add_argument("-o", "--output", default=None,
                   help="output OUT.exr (OUT.png and OUT.json are written beside it); default: <scene name>.exr")
    p.add_argument("--method", default="reference", choices=None,
                   help=f"one of: {', '.join(method_names())} (default reference)")
    p.add_argument("--width", type=int, help="film width in pixels (default: the scene's)")
    p.add_argument("--height", type=int, help="film height in pixels (default: the scene's)")
    p.add_argument("--vpls", type=int, help="number of VPLs (default: the scene's $vpls, else 1024)")
    p.add_argument("--cache-points", type=int, help="number of cache points (sampled methods)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--spp", type=int, help="VPL samples per pixel (sampled methods)")
    g.add_argument("--time-budget", type=float, metavar="SECONDS", help="render progressively for this long")
    p.add_argument("--mis", choices=("alpha-max", "balance"), default="alpha-max",
                   help="MIS heuristic over the sampling techniques (default alpha-max)")
    p.add_argument("--delta", type=float, default=None, help="aic: insertion threshold (L1 in [0, 2], default 0.25)")
    p.add_argument("--initial-fraction", type=float, default=None,
                   help="aic: share of the cache points placed by clustering (default 0.6)")
    p.add_argument("--d-max", type=float, default=None, help="aic: Clarberg search range in scene units")
    p.add_argument("--cache-viz", metavar="OUT.png", default=None,
                   help="write the cache points over the image (initial red, inserted cyan)")
    p.add_argument("--seed", type=int, default=0, help="seed of cache placement and pixel sampling (default 0)")
    p.add_argument("--vpl-seed", type=int, default=0, help="seed of the VPL set alone (default 0)")
    p.add_argument("--set", dest="params", action="append", type=_param, default=[], metavar="NAME=VALUE",
                   help="override a scene $parameter (repeatable)")
    p.add_argument("--clamp-mode", choices=("rmin", "gmax", "none"), default="rmin",
                   help="bound of the geometry term (default rmin)")
    p.add_argument("--clamp", type=float, default=None,
                   help="r_min in scene units (rmin; default 0.03 x scene diagonal) or g_max (gmax)")
    p.add_argument("--tile-entries", type=int, default=1 << 20, help="receiver x VPL pairs per tile (memory bound)")
    p.add_argument("--threads", type=int, default=None, help="Embree threads (default: every core)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bars or summary")
    p.add_argument("--version", action="version", version=f"aic_cl {__version__}")
    return p


def _check_output(path: str):
    from .film import output_paths

    paths = output_paths(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise AicError(f"output {path!r}: folder {folder!r} does not exist")
    if not os.access(folder, os.W_OK):
        raise AicError(f"output {path!r}: folder {folder!r} is not writable")
    for p in paths.values():
        if os.path.isdir(p):
            raise AicError(f"output {p!r} is a folder")
    return paths


def render_main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(format="aic-render: %(message)s", level=logging.ERROR if args.quiet else logging.WARNING)
    try:
        from . import bundled_scene, load_scene, render
        from .film import write_outputs
        from .methods import get_method
        from .settings import RenderSettings

        get_method(args.method)  # unknown names fail before loading anything
        scene_path = args.scene or bundled_scene("cornell-box")
        if not os.path.isfile(scene_path):
            raise AicError(f"scene file {scene_path!r} not found")
        name = os.path.basename(os.path.dirname(scene_path)) if os.path.basename(scene_path) == "scene.xml" \
            else os.path.splitext(os.path.basename(scene_path))[0]
        out = args.output or f"{name}.exr"
        _check_output(out)
        settings = RenderSettings(
            width=args.width, height=args.height, vpls=args.vpls, vpl_seed=args.vpl_seed, seed=args.seed,
            cache_points=args.cache_points, spp=args.spp, time_budget=args.time_budget,
            clamp_mode=args.clamp_mode, clamp=args.clamp, tile_entries=args.tile_entries,
            threads=args.threads, quiet=args.quiet, mis=args.mis,
            **{k: v for k, v in (("delta", args.delta), ("initial_fraction", args.initial_fraction),
                                 ("d_max", args.d_max)) if v is not None},
        )
        if args.cache_viz:
            if not getattr(get_method(args.method), "uses_cache", False):
                raise AicError(f"--cache-viz needs a method with cache points, not {args.method!r}")
            if not args.cache_viz.lower().endswith(".png"):
                raise AicError(f"--cache-viz {args.cache_viz!r}: the picture is a .png")
            viz_dir = os.path.dirname(os.path.abspath(args.cache_viz))
            if not os.path.isdir(viz_dir):
                raise AicError(f"--cache-viz {args.cache_viz!r}: folder {viz_dir!r} does not exist")
        scene = load_scene(scene_path, **dict(args.params))
        settings.resolve(scene)  # every setting checked against the scene before work
        result = render(scene, method=args.method, settings=settings)
        paths = write_outputs(out, result.image, result.stats)
        if args.cache_viz:
            from .film import cache_points_picture, write_srgb_png
            rec = result.records
            write_srgb_png(args.cache_viz, cache_points_picture(result.image, rec.receivers.pixel, rec.inserted))
    except AicError as exc:
        print(f"aic-render: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("aic-render: interrupted; no output written", file=sys.stderr)
        return 130
    if not args.quiet:
        st = result.stats
        stages = ", ".join(f"{k} {v:.2f}s" for k, v in st["stages"].items())
        spp = f", {st['spp']} spp" + (" (interrupted)" if st.get("interrupted") else "") if st["method"] != "reference" else ""
        print(f"{paths['exr']}: {st['width']}x{st['height']}, {st['method']}, {st['vpls']} VPLs{spp}, "
              f"{st['time_s']:.2f}s ({stages}); {sum(st['rays'].values()):,} rays")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(render_main())
