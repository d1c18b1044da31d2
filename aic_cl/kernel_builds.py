"""Every kernel build the renderer can ask for, and a check that each builds with an empty log.

    python -m aic_cl.kernel_builds            # builds them all on the default device
    python -m aic_cl.kernel_builds --list     # prints the builds

A build is a source stem of ``cl/`` and its ``-D`` flags.  The flags a render passes come
from three places, and this module spans each of them:

* the VPL kernels (``contrib``, ``sample``, ``rays``): the scene's kernel features
  (:data:`aic_cl.features.KERNEL_FEATURES`, ``spot_vpls`` implying ``omni_vpls``,
  ``anisotropic`` implying ``microfacet``, ``microfacet`` implying ``glossy``) and the
  clamp (``rmin``, ``gmax`` or none): every combination without ``depth_limit`` (72), and
  ``depth_limit`` with every lobe and light set under ``rmin`` and with the full set under
  the other clamps (26: its one selection on G is independent of the clamp's code), 98 in all;
* the sampler (``sample``): the mixture's cache points per receiver ``AIC_M`` (1 ..
  :data:`aic_cl.settings.MAX_NEIGHBOURS`), its techniques ``AIC_T`` (1 for ``uniform`` and
  for the cache methods' mixture sampler, 4 for their techniques sampler), the MIS
  heuristic, the table (``AIC_TABLE16``, the mixture sampler's 16-bit table) and the search
  (``AIC_SEARCH_FIXED``): each mixture kind (:data:`MIXTURE_KINDS`) with every feature
  combination, and every ``AIC_M`` with the techniques sampler (with and without the
  balance heuristic) and the mixture sampler (each table) under the empty and the full
  feature set (the cache points per receiver size arrays, they select no code);
* ``weights``: every ``AIC_M``; ``cdf``, ``cluster``, ``distributions``, ``rng``: no flags.

A non-empty log is a defect even when the build succeeds: on another CPU the same
warning may be an error, and it is chatter a user should never see.  The classic case is
a vector wider than 16 bytes crossing a function boundary, which changes the calling
convention between CPUs with and without AVX / AVX-512.
"""

from __future__ import annotations

import argparse
import itertools
import sys

from . import opencl
from .cache.distributions import TECHNIQUES
from .features import KERNEL_FEATURES
from .points import Clamp
from .sample import mixture_flags
from .settings import MAX_NEIGHBOURS

__all__ = ["vpl_feature_sets", "all_builds", "check_builds", "main", "MIXTURE_KINDS"]

#: every stem of cl/ with a kernel
STEMS = ("cdf", "cluster", "contrib", "distributions", "rays", "rng", "sample", "weights")

_T = len(TECHNIQUES)
#: the sampler's kinds (the arguments of :func:`aic_cl.sample.mixture_flags` but M = 3): uniform;
#: the cache methods' mixture sampler, its 16-bit table and its fixed-trip search; their
#: techniques sampler with alpha-max and balance, and with alpha-max and the fixed-trip search
MIXTURE_KINDS = [(1, 1, False), (3, 1, False), (3, 1, False, "fixed16"), (3, 1, False, "float32", "fixed"),
                 (3, _T, False), (3, _T, True), (3, _T, False, "float32", "fixed")]
#: the kinds each AIC_M is built with: (T, balance, table) of the techniques sampler and the mixture sampler
_PER_M = ((_T, False), (_T, True), (1, False), (1, False, "fixed16"))


def vpl_feature_sets() -> list[dict]:
    """Every kernel-feature dict a scene can produce (clamp included): 3 clamps x 4 lobe sets x 3 x 2
    without ``depth_limit``, then with it 4 lobe sets x 3 x 2 under ``rmin`` and the full set
    under ``gmax`` and no clamp."""
    assert KERNEL_FEATURES == ("glossy", "microfacet", "anisotropic", "omni_vpls", "spot_vpls", "directional_vpls",
                               "depth_limit"), \
        "a new kernel feature must join vpl_feature_sets"
    clamps = (Clamp("rmin", 0.1), Clamp("gmax", 5.0), Clamp("none"))
    lights = ((False, False), (True, False), (True, True))  # (omni, spot): spot implies omni
    # (glossy, microfacet, anisotropic): anisotropic implies microfacet, microfacet implies glossy
    lobes = ((False, False, False), (True, False, False), (True, True, False), (True, True, True))
    out = []
    for clamp, (glossy, micro, aniso), (omni, spot), directional in itertools.product(clamps, lobes, lights,
                                                                                       (False, True)):
        out.append({**clamp.features, "glossy": glossy, "microfacet": micro, "anisotropic": aniso, "omni_vpls": omni,
                    "spot_vpls": spot, "directional_vpls": directional})
    limited = [{**f, "depth_limit": True} for f in out if "clamp_rmin" in f]
    full = {k: v for k, v in out[-1].items() if k != "clamp_rmin"}  # every lobe and light, no clamp key
    limited += [{**f, **full, "depth_limit": True} for f in (Clamp("gmax", 5.0).features, {})]
    return out + limited


def all_builds() -> list[tuple[str, tuple[str, ...]]]:
    """(stem, flags) of every build the renderer can ask for, each once."""
    feature_sets = vpl_feature_sets()
    builds = [("cdf", ()), ("cluster", ()), ("distributions", ()), ("rng", ())]
    builds += [("weights", (f"-DAIC_M={m}",)) for m in range(1, MAX_NEIGHBOURS + 1)]
    builds += [("rays", ()), ("rays", ("-DAIC_DIRECTIONAL_VPLS",))]
    for feats in feature_sets:
        flags = opencl.flags_from_features(feats)
        builds.append(("contrib", flags))
        builds += [("sample", flags + mixture_flags(*k)) for k in MIXTURE_KINDS]
    for feats in (feature_sets[0], feature_sets[-1]):  # rmin with nothing, and everything with no clamp
        flags = opencl.flags_from_features(feats)
        builds += [("sample", flags + mixture_flags(m, *k)) for m in range(1, MAX_NEIGHBOURS + 1) for k in _PER_M]
    return list(dict.fromkeys(builds))


def covering_builds() -> list[tuple[str, tuple[str, ...]]]:
    """A subset of :func:`all_builds` that still compiles every kernel file, every feature set
    (in ``contrib`` and in ``sample``), every sampler kind (each with a quarter of the feature
    sets, in turn) and ``AIC_M`` at 1, 3 and its largest: a third of the builds and a quarter of
    the sampler's (its builds cost the most), for the
    default test run; the slow test and ``python -m aic_cl.kernel_builds`` build them all."""
    feature_sets = vpl_feature_sets()
    kinds = MIXTURE_KINDS
    builds = [b for b in all_builds() if b[0] not in ("contrib", "sample", "weights")]
    builds += [("weights", (f"-DAIC_M={m}",)) for m in (1, 3, MAX_NEIGHBOURS)]
    for i, feats in enumerate(feature_sets):
        flags = opencl.flags_from_features(feats)
        builds += [("contrib", flags), ("sample", flags + mixture_flags(*kinds[i % len(kinds)]))]
    for feats in (feature_sets[0], feature_sets[-1]):
        flags = opencl.flags_from_features(feats)
        builds += [("sample", flags + mixture_flags(m, *k)) for m in (1, 3, MAX_NEIGHBOURS) for k in _PER_M]
    full = set(all_builds())
    assert all(b in full for b in builds)
    return list(dict.fromkeys(builds))


def check_builds(ctx=None, builds=None, progress=None) -> list[tuple[str, tuple[str, ...], str]]:
    """Build each of ``builds`` (default :func:`all_builds`) on ``ctx``; returns the
    (stem, flags, log) of those whose log is not empty.  A failed build raises
    :class:`aic_cl.errors.KernelBuildError`."""
    ctx = ctx or opencl.get_context()
    bad = []
    for i, (stem, flags) in enumerate(all_builds() if builds is None else builds):
        log = opencl.build_log(ctx, stem, flags)
        if log:
            bad.append((stem, flags, log))
        if progress:
            progress(i)
    return bad


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m aic_cl.kernel_builds",
                                description="Build every kernel configuration; fail on any compiler output.")
    p.add_argument("--list", action="store_true", help="print the builds and exit")
    args = p.parse_args(argv)
    builds = all_builds()
    if args.list:
        for stem, flags in builds:
            print(stem, " ".join(flags))
        return 0
    dev = opencl.get_context().devices[0]
    bad = check_builds(builds=builds)
    for stem, flags, log in bad:
        print(f"cl/{stem}.cl ({' '.join(flags) or 'no flags'}):\n{log}\n")
    print(f"{len(builds)} builds on {dev.name} ({dev.platform.version}): "
          f"{len(builds) - len(bad)} clean, {len(bad)} with compiler output")
    return 1 if bad else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
