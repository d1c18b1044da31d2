"""Command-line tools: ``aic-render`` (also ``python -m aic_cl``) and ``aic-compare``.

Argument parsing and checks only; the work is done by the public API
(:mod:`aic_cl.report` for ``aic-compare``).  A mistake in the input prints one line
``aic-render: error: ...`` (``aic-compare: error: ...``) and exits with status 2, before
any rendering and without leaving an output file (or output folder) behind.  A kernel
that fails to build is the project's fault: ``aic-render: internal error: ...`` with the
kernel file and the compiler's log, status 70.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

from . import __version__
from .errors import AicError, KernelBuildError

__all__ = ["render_main", "build_parser", "compare_main", "build_compare_parser", "EX_SOFTWARE"]

#: exit status of an internal error (a kernel that does not build): sysexits.h's EX_SOFTWARE
EX_SOFTWARE = 70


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
    from .settings import SAMPLERS, SEARCH_SETTINGS, TABLES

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
    p.add_argument("--sampler", choices=SAMPLERS, default=None,
                   help="ic, aic: draw from one distribution per cache point, its four techniques' mixture "
                        "(mixture, the default), or from the four techniques (techniques)")
    p.add_argument("--mis", choices=("alpha-max", "balance"), default=None,
                   help="MIS heuristic of --sampler techniques (default alpha-max); the mixture sampler's "
                        "estimate is the balance heuristic")
    p.add_argument("--table", choices=TABLES, default=None,
                   help="ic, aic: the table of the mixture sampler, float32 CDFs (the default) or the 16-bit "
                        "two-level table (fixed16, about half the bytes)")
    p.add_argument("--search", choices=SEARCH_SETTINGS, default=None,
                   help="ic, aic: search the float32 table with its guide tables (guided, the default) or by a "
                        "fixed-trip binary search (fixed); the same draws")
    p.add_argument("--delta", type=float, default=None, help="aic: insertion threshold (L1 in [0, 2], default 0.25)")
    p.add_argument("--initial-fraction", type=float, default=None,
                   help="aic: share of the cache points placed by clustering (default 0.6)")
    p.add_argument("--cluster-stop", choices=("target", "thresholds"), default=None,
                   help="aic: where clustering stops: the budget's number of clusters (target, default) or the "
                        "paper's count and box-size thresholds")
    p.add_argument("--d-max", type=float, default=None, help="aic: Clarberg search range in scene units")
    p.add_argument("--cache-viz", metavar="OUT.png", default=None,
                   help="write the cache points over the image (initial red, inserted cyan)")
    p.add_argument("--seed", type=int, default=0, help="seed of cache placement and pixel sampling (default 0)")
    p.add_argument("--vpl-seed", type=int, default=0, help="seed of the VPL set alone (default 0)")
    p.add_argument("--set", dest="params", action="append", type=_param, default=[], metavar="NAME=VALUE",
                   help="override a scene $parameter (repeatable)")
    p.add_argument("--max-depth", type=int, default=None, metavar="N",
                   help="the integrator's max_depth, as Mitsuba means it (-1 unbounded, 2 direct light only, "
                        "3 one bounce, ...); default: the scene's")
    p.add_argument("--clamp-mode", choices=("rmin", "gmax", "none"), default="rmin",
                   help="bound of the geometry term (default rmin)")
    p.add_argument("--clamp", type=float, default=None,
                   help="r_min in scene units (rmin; default 0.03 x scene diagonal) or g_max (gmax)")
    _convergence_args(p)
    _progressive_args(p)
    p.add_argument("--tile-entries", type=int, default=1 << 20, help="receiver x VPL pairs per tile (memory bound)")
    p.add_argument("--threads", type=int, default=None, help="Embree threads (default: every core)")
    _cluster_args(p, "image tiles")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bars or summary")
    p.add_argument("--version", action="version", version=f"aic_cl {__version__}")
    return p


def _convergence_args(p, reference_passes: int | None = None):
    """The convergence options (--compensate, --vpl-importance and their knobs), one declaration
    for aic-render and aic-compare, into parser or group ``p``; with ``reference_passes``
    (aic-compare) also --reference-compensate-passes, of that default."""
    p.add_argument("--compensate", type=int, default=0, metavar="K",
                   help="pay back the light the bound removes by gathering, K gathers deep (default 0: off)")
    p.add_argument("--compensate-samples", type=int, default=1, metavar="S",
                   help="--compensate: BSDF rays per receiver and camera pass (default 1)")
    p.add_argument("--compensate-vpls", type=int, default=1024, metavar="N",
                   help="--compensate: VPLs each gather sums, a reweighted subset (default 1024; 0: all)")
    if reference_passes is not None:
        p.add_argument("--reference-compensate-passes", type=int, default=reference_passes, metavar="P",
                       help="--compensate: independent compensation passes the reference averages "
                            f"(default {reference_passes})")
    p.add_argument("--vpl-importance", type=float, default=0.0, metavar="K",
                   help="VPLs where the camera looks: keep --vpls of K x --vpls candidates by their light at "
                        "sampled shading points, reweighted (unbiased; default 0: off)")
    p.add_argument("--vpl-importance-rounds", type=int, default=1, metavar="R",
                   help="--vpl-importance in R rounds, each weighing a candidate's light relative to what the "
                        "earlier rounds' VPLs bring there (default 1)")


def _convergence_settings(args) -> dict:
    """The settings of :func:`_convergence_args`' options that aic-render and aic-compare share."""
    return dict(compensate=args.compensate, compensate_samples=args.compensate_samples,
                compensate_vpls=args.compensate_vpls, vpl_importance=args.vpl_importance,
                vpl_importance_rounds=args.vpl_importance_rounds)


def _progressive_args(p):
    g = p.add_argument_group("progressive rendering (docs/DESIGN.md, \"Progressive renders\")")
    g.add_argument("--consistent", action="store_true",
                   help="a new VPL set every --set-passes passes, averaged: converges to the scene's solution")
    g.add_argument("--pixel-filter", choices=("centre", "scene", "box", "tent", "gaussian"), default=None,
                   help="centre: one ray through each pixel centre (default without --consistent); scene: "
                        "jittered rays filtered with the film's rfilter (default with --consistent); or that filter")
    g.add_argument("--camera-seed", type=int, default=0, help="seed of the camera rays' jitter (default 0)")
    g.add_argument("--set-passes", type=int, default=1, metavar="K", help="--consistent: passes per VPL set (default 1)")
    g.add_argument("--pass-spp", type=int, default=4, metavar="S",
                   help="VPL samples per pixel of each camera pass of a sampled method (default 4)")
    g.add_argument("--clamp-fade", type=float, default=None, metavar="B",
                   help="--consistent: VPL set j bounds G with r_min (j+1)^-B (default 0.25; 0: fixed)")


def _progressive_settings(args) -> dict:
    return dict(consistent=args.consistent, pixel_filter=args.pixel_filter, camera_seed=args.camera_seed,
                set_passes=args.set_passes, pass_spp=args.pass_spp, clamp_fade=args.clamp_fade)


def _cluster_args(p, what: str):
    g = p.add_mutually_exclusive_group()
    g.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help=f"render the {what} as tasks of the Dask scheduler at ADDRESS (tcp://host:8786); "
                        "needs aic_cl[distributed]")
    g.add_argument("--workers", type=int, metavar="N", default=None,
                   help=f"render the {what} on a local Dask cluster of N worker processes")


def _client(args):
    """A context manager giving the Dask client the flags ask for, or None."""
    import contextlib

    if args.scheduler is None and args.workers is None:
        return contextlib.nullcontext()
    from .distributed import connect, require
    require()  # imports Dask, which sets its own loggers to INFO: the CLI shows warnings only
    logging.getLogger("distributed").setLevel(logging.ERROR if args.quiet else logging.WARNING)
    return connect(args.scheduler, args.workers)


def _check_cluster_args(args):
    """Before any work: the optional packages are there and --workers is sensible."""
    if args.scheduler is None and args.workers is None:
        return
    from .distributed import require
    flag = "--scheduler" if args.scheduler is not None else "--workers"
    require(flag)
    if args.workers is not None and args.workers < 1:
        raise AicError(f"--workers {args.workers} must be at least 1")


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
        from .settings import check_scene_params
        from .film import write_outputs
        from .methods import get_method
        from .settings import RenderSettings

        get_method(args.method)  # unknown names fail before loading anything
        _check_cluster_args(args)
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
            clamp_mode=args.clamp_mode, clamp=args.clamp, tile_entries=args.tile_entries, threads=args.threads,
            quiet=args.quiet, mis=args.mis, **_convergence_settings(args), **_progressive_settings(args),
            **{k: v for k, v in (("delta", args.delta), ("initial_fraction", args.initial_fraction),
                                 ("cluster_stop", args.cluster_stop), ("d_max", args.d_max),
                                 ("sampler", args.sampler), ("table", args.table), ("search", args.search))
                 if v is not None},
        )
        if args.cache_viz:
            if not getattr(get_method(args.method), "uses_cache", False):
                raise AicError(f"--cache-viz needs a method with cache points, not {args.method!r}")
            if not args.cache_viz.lower().endswith(".png"):
                raise AicError(f"--cache-viz {args.cache_viz!r}: the picture is a .png")
            viz_dir = os.path.dirname(os.path.abspath(args.cache_viz))
            if not os.path.isdir(viz_dir):
                raise AicError(f"--cache-viz {args.cache_viz!r}: folder {viz_dir!r} does not exist")
        if args.max_depth is not None and args.max_depth < -1:
            raise AicError(f"--max-depth {args.max_depth}: must be -1 (unbounded) or at least 0")
        scene = load_scene(scene_path, **dict(args.params))
        check_scene_params(scene, dict(args.params))
        if args.max_depth is not None:
            scene = scene.replace(max_depth=args.max_depth)
        settings.resolve(scene)  # every setting checked against the scene before work
        with _client(args) as client:
            result = render(scene, method=args.method, settings=settings, client=client)
        paths = write_outputs(out, result.image, result.stats)
        if args.cache_viz:
            from .film import cache_points_picture, write_srgb_png
            rec = result.cache_points
            write_srgb_png(args.cache_viz, cache_points_picture(result.image, rec.receivers.pixel, rec.inserted))
    except AicError as exc:
        print(f"aic-render: error: {exc}", file=sys.stderr)
        return 2
    except KernelBuildError as exc:
        print(f"aic-render: internal error: {exc}", file=sys.stderr)
        return EX_SOFTWARE
    except KeyboardInterrupt:
        print("aic-render: interrupted; no output written", file=sys.stderr)
        return 130
    if not args.quiet:
        st = result.stats
        stages = ", ".join(f"{k} {v:.2f}s" for k, v in st["stages"].items())
        spp = f", {st['spp']} spp" + (" (interrupted)" if st.get("interrupted") else "") if st["method"] != "reference" else ""
        if "vpl_sets" in st:  # a progressive render
            spp += f", {st['passes']} passes ({st['pixel_filter']}), {st['vpl_sets']} VPL set(s)"
        print(f"{paths['exr']}: {st['width']}x{st['height']}, {st['method']}, {st['vpls']} VPLs{spp}, "
              f"{st['time_s']:.2f}s ({stages}); {sum(st['rays'].values()):,} rays")
    return 0


def build_compare_parser() -> argparse.ArgumentParser:
    from .methods import method_names
    from .protocol import MIN_SEEDS
    from .report.plan import REFERENCE_COMPENSATE_PASSES
    from .settings import SAMPLERS

    sampled = ", ".join(m for m in method_names() if m != "reference")
    p = _Parser(prog="aic-compare",
                description="Equal-time comparison of rendering methods against the all-VPL reference: RMSE at "
                            "several time budgets and seeds, the time split, error pictures, close-ups and "
                            "accuracy knobs, written as report.md / report.html / results.json.")
    p.add_argument("scene", nargs="?", default=None,
                   help="scene file (Mitsuba XML subset, or a mesh); default: the bundled Cornell box")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output folder (created; reused if it exists, with its reference cache); "
                        "default: compare-<scene name>")
    p.add_argument("--methods", default="uniform,ic,aic", help=f"comma-separated, from: {sampled} (default uniform,ic,aic)")
    p.add_argument("--budgets", default="2,4,8,16,32", metavar="T,T,...",
                   help="time budgets in seconds per image, cache generation included (default 2,4,8,16,32)")
    p.add_argument("--seeds", type=int, default=MIN_SEEDS,
                   help=f"renders per method and budget, seeds 0..N-1 (default {MIN_SEEDS}, the fewest that decide)")
    p.add_argument("--width", type=int, help="film width in pixels (default: the scene's)")
    p.add_argument("--height", type=int, help="film height in pixels (default: the scene's)")
    p.add_argument("--vpls", type=int, help="number of VPLs (default: the scene's $vpls, else 1024)")
    p.add_argument("--cache-points", type=int, help="cache points of ic and aic (default: the scene's $cache_points)")
    p.add_argument("--vpl-seed", type=int, default=0, help="seed of the VPL set (default 0)")
    p.add_argument("--set", dest="params", action="append", type=_param, default=[], metavar="NAME=VALUE",
                   help="override a scene $parameter (repeatable)")
    p.add_argument("--clamp-mode", choices=("rmin", "gmax", "none"), default="rmin",
                   help="bound of the geometry term (default rmin)")
    p.add_argument("--clamp", type=float, default=None, help="r_min (rmin) or g_max (gmax)")
    p.add_argument("--sampler", choices=SAMPLERS, default=None,
                   help="ic, aic: one distribution per cache point (mixture, the default) or its four techniques")
    p.add_argument("--mis", choices=("alpha-max", "balance"), default=None,
                   help="MIS heuristic of the techniques sampler (default: the sampler's own)")
    p.add_argument("--consistent", action="store_true",
                   help="timed renders draw a new VPL set every pass and jitter their pixels (the reference stays "
                        "one VPL set's; compare against --ground-truth)")
    g = p.add_argument_group("convergence options (as aic-render's; every timed render and the reference take them: "
                             "docs/DESIGN.md, \"Comparing methods\")")
    _convergence_args(g, reference_passes=REFERENCE_COMPENSATE_PASSES)
    p.add_argument("--baseline", default="ic", help="denominator of the ratios (default ic; the first method if absent)")
    p.add_argument("--ground-truth", metavar="FILE.exr", default=None,
                   help="an external ground truth of the same size (e.g. converged path tracing): errors against it "
                        "are reported next to those against the reference")
    p.add_argument("--mitsuba", action=argparse.BooleanOptionalAction, default=None,
                   help="also render the scene file with Mitsuba 3's path tracer at every budget and seed and report "
                        "its error against --ground-truth (default: on when a ground truth is given and Mitsuba "
                        "is installed)")
    p.add_argument("--sweep", action=argparse.BooleanOptionalAction, default=True,
                   help="also sweep the accuracy knobs (cache points, spp, delta) at one budget (default on)")
    p.add_argument("--sweep-budget", type=float, default=None, metavar="T",
                   help="budget of the knob sweep (default: the crop budget)")
    p.add_argument("--sweep-cache-points", default=None, metavar="N,N,...", help="default C/2, C, 2C")
    p.add_argument("--sweep-spp", default=None, metavar="S,S,...",
                   help="default: half, once and twice the spp the baseline reached at the sweep budget")
    p.add_argument("--sweep-delta", default=None, metavar="D,D,...", help="default 0.125, 0.25, 0.5")
    p.add_argument("--crop-budget", type=float, default=None, metavar="T",
                   help="budget of the pictures and close-ups, one of --budgets (default: the middle one)")
    p.add_argument("--crops", default=None, metavar="x,y,w,h;...",
                   help="close-up regions in pixels (default: two, where the methods' errors differ most)")
    p.add_argument("--cache-dir", default=None, metavar="DIR", help="reference cache folder (default OUT/cache)")
    p.add_argument("--threads", type=int, default=None, help="Embree threads (default: every core)")
    _cluster_args(p, "reference's tiles and the timed renders")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    p.add_argument("--version", action="version", version=f"aic_cl {__version__}")
    return p


def compare_main(argv: list[str] | None = None) -> int:
    """``aic-compare``: see :mod:`aic_cl.report`."""
    import shlex

    parser = build_compare_parser()
    args = parser.parse_args(argv)
    try:
        from .report import CompareConfig, prepare, run_comparison
        from .report.plan import _scene_name

        scene = args.scene
        out = args.out or f"compare-{_scene_name(scene) if scene else 'cornell-box'}"
        config = CompareConfig(
            scene=scene, out=out, methods=args.methods, budgets=args.budgets, seeds=args.seeds, width=args.width,
            height=args.height, vpls=args.vpls, cache_points=args.cache_points, vpl_seed=args.vpl_seed,
            params=dict(args.params), clamp_mode=args.clamp_mode, clamp=args.clamp, mis=args.mis, sampler=args.sampler,
            ground_truth=args.ground_truth, sweep=args.sweep, sweep_budget=args.sweep_budget,
            sweep_cache_points=args.sweep_cache_points, sweep_spp=args.sweep_spp, sweep_delta=args.sweep_delta,
            crop_budget=args.crop_budget, crops=args.crops, baseline=args.baseline, cache_dir=args.cache_dir,
            threads=args.threads, quiet=args.quiet, scheduler=args.scheduler, workers=args.workers,
            consistent=args.consistent, mitsuba=args.mitsuba,
            reference_compensate_passes=args.reference_compensate_passes, **_convergence_settings(args),
            command=" ".join(["aic-compare"] + [shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv)]))
        plan = prepare(config)  # every check, before any work or any file
        if args.scheduler is not None or args.workers is not None:
            logging.getLogger("distributed").setLevel(logging.ERROR if args.quiet else logging.WARNING)
        results = run_comparison(plan)
    except AicError as exc:
        print(f"aic-compare: error: {exc}", file=sys.stderr)
        return 2
    except KernelBuildError as exc:
        print(f"aic-compare: internal error: {exc}", file=sys.stderr)
        return EX_SOFTWARE
    except KeyboardInterrupt:
        print("aic-compare: interrupted; no report written (the reference cache is kept)", file=sys.stderr)
        return 130
    if not args.quiet:
        base = plan.baseline
        for m in plan.methods:
            ratios = ", ".join(f"{r['budget']:g}s {r['ratio']:.3f}" for r in results["summary"][m])
            print(f"{m}: RMSE/{base} {ratios}")
        print(os.path.join(plan.out, "report.md"))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(render_main())
