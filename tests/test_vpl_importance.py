"""VPLs where the camera looks (aic_cl.vpl_importance): inclusion probabilities, the
systematic sample, and the kept set's reference unbiased against the candidates'."""

import json

import numpy as np
import pytest

import aic_cl
from aic_cl.contrib import DeviceVPLs
from aic_cl.errors import SettingsError
from aic_cl.executor import LocalExecutor
from aic_cl.frame import prepare_frame
from aic_cl.rays import RayBuilder
from aic_cl.scene import DirectionalLight
from aic_cl.settings import RenderSettings
from aic_cl.vpl_importance import (EPS, FLOOR, SAMPLE_POINTS, accept, candidate_light, inclusion_probabilities,
                                   point_light, relative_weight, reweighted, systematic_sample)

from _scenes import occluded_scene, window_room


def sun_room(res=24):
    """The window room under a slanted sun at one bounce: the interior is lit through the
    ceiling's opening, most light paths' first bounce lands where the camera looks little."""
    d = np.array([0.3, 0.2, -1.0])
    return window_room(res=res, max_depth=3, sun=DirectionalLight(d / np.linalg.norm(d), (2, 2, 2)))


def test_inclusion_probabilities_sum_to_the_count_within_their_bounds():
    rng = np.random.default_rng(1)
    phi = rng.pareto(1.0, 1019) * (rng.random(1019) < 0.7)  # heavy-tailed, 30 % unlit
    for count in (1, 100, 500, 1018):
        p = inclusion_probabilities(phi, count)
        assert abs(p.sum() - count) < 1e-9 * count
        assert p.max() <= 1.0 and p.min() >= FLOOR * count / len(phi) * (1 - 1e-12)
        order = np.argsort(phi, kind="stable")
        assert np.all(np.diff(p[order]) >= -1e-12)  # more light, more likely kept
        free = (p < 1) & (p > p.min())
        if free.sum() > 1:  # proportional to the light between the bounds
            ratio = p[free] / phi[free]
            assert np.allclose(ratio, ratio[0], rtol=1e-9)
    assert np.all(inclusion_probabilities(phi, 2000) == 1)
    few = inclusion_probabilities(np.r_[np.ones(10), np.zeros(90)], 50)  # too few lit: they all stay
    assert np.all(few[:10] == 1) and np.allclose(few[10:], 40 / 90)


def test_systematic_sample_keeps_the_count_and_each_entry_with_its_probability():
    """20,000 offsets: exactly round(sum p) entries each time; each entry's frequency within
    4.5 binomial standard deviations of its p (neighbouring entries' counts are correlated,
    so no chi-square over them)."""
    rng = np.random.default_rng(7)
    p = inclusion_probabilities(rng.pareto(1.5, 257), 64)
    trials = 20000
    hits = np.zeros(len(p))
    for u in rng.random(trials):
        keep = systematic_sample(p, u)
        assert len(keep) == 64
        hits[keep] += 1
    sd = np.sqrt(trials * p * (1 - p))
    part = p < 1
    z = (hits - trials * p)[part] / sd[part]
    assert np.all(np.abs(z) < 4.5), z[np.abs(z) >= 4.5]
    assert np.all(hits[~part] == trials)


def _reference_with(frame, vpls):
    frame.vpls = vpls
    frame.device_vpls = DeviceVPLs(frame.queue, vpls, frame.clamp, frame.features.kernel)
    frame.rays = RayBuilder.for_vpls(frame.queue, vpls, frame.tracer.eps, frame.features.kernel)
    return LocalExecutor().reference(frame)


def kept_set_bias(scene, count=60, factor=4, draws=48, rounds=1):
    """(mean over ``draws`` kept sets of their reference, its standard error, the kept sets'
    references, the candidates' reference), each (receivers, 3) float64: one candidate set
    of ``factor x count`` plain VPLs.  One round: their light at SAMPLE_POINTS receivers,
    independent offsets; ``rounds`` > 1: every draw runs the rounds (fresh sample points and
    offsets, each round's probabilities from the earlier rounds' kept VPLs)."""
    frame = prepare_frame(scene, RenderSettings(vpls=count * factor, quiet=True))
    try:
        cands = frame.vpls
        rng = np.random.default_rng(3)
        full = _reference_with(frame, cands).astype(np.float64)
        if rounds == 1:
            pick = np.sort(rng.choice(len(frame.receivers), min(SAMPLE_POINTS, len(frame.receivers)), replace=False))
            p = inclusion_probabilities(candidate_light(frame, cands, frame.receivers.take(pick)), count)
            sets = [reweighted(cands, systematic_sample(p, u), p) for u in rng.random(draws)]
        else:
            sets = []
            for _ in range(draws):
                keep, p, _, _ = accept(frame, cands, count, rounds, rng)
                assert len(keep) == count
                sets.append(reweighted(cands, keep, p))
        kept = np.stack([_reference_with(frame, v) for v in sets]).astype(np.float64)
    finally:
        frame.close()
    return kept.mean(axis=0), kept.std(axis=0, ddof=1) / np.sqrt(draws), kept, full


@pytest.mark.parametrize("scene,rounds", [("sun_room", 1), ("occluded", 1), ("sun_room", 3), ("occluded", 2)])
def test_kept_set_reference_is_unbiased_against_the_candidates(scene, rounds):
    """The sun room at max_depth 5 and the floor under an area light with a blocker, in one
    round and in several: over 48 independent draws the kept sets' mean image is the
    candidates' reference, the image mean within 4 standard errors and every lit receiver
    within 5 (float32 sums: + 1e-5 relative)."""
    scene = sun_room().replace(max_depth=5) if scene == "sun_room" else occluded_scene(res=24, max_depth=3)
    mean, se, kept, full = kept_set_bias(scene, rounds=rounds)
    means = kept.mean(axis=(1, 2))
    assert abs(means.mean() - full.mean()) <= 4 * means.std(ddof=1) / np.sqrt(len(means)) + 1e-6 * full.mean()
    lit = se > 1e-6 * full.max()
    z = np.abs(mean - full)[lit] / (se[lit] + 1e-5 * full[lit])
    assert z.max() < 5, z.max()
    assert lit.sum() > 0.5 * lit.size


def test_rounds_weigh_light_relative_to_what_the_earlier_rounds_brought():
    """relative_weight: 1 / (E + EPS mean E), None when the earlier rounds brought nothing;
    point_light and candidate_light sum the same pair terms (one total); a later round's
    probabilities differ from the first round's form on the same candidates."""
    e = np.array([0.0, 1.0, 3.0])
    assert np.allclose(relative_weight(e), 1 / (e + EPS * 4 / 3))
    assert relative_weight(np.zeros(4)) is None and relative_weight(np.zeros(0)) is None
    frame = prepare_frame(sun_room(res=16), RenderSettings(vpls=200, quiet=True))
    try:
        pts = frame.receivers.take(np.arange(0, len(frame.receivers), 3))
        by_vpl, by_point = candidate_light(frame, frame.vpls, pts), point_light(frame, frame.vpls, pts)
        assert by_vpl.sum() > 0 and np.isclose(by_vpl.sum(), by_point.sum(), rtol=1e-12)
        w = relative_weight(by_point)
        weighted = candidate_light(frame, frame.vpls, pts, w)
        assert np.isclose(weighted.sum(), (by_point * w).sum(), rtol=1e-12)
        keep, p, phi, points = accept(frame, frame.vpls, 50, 2, np.random.default_rng(0))
        assert len(keep) == 50 and points == 2 * min(SAMPLE_POINTS, len(frame.receivers))
        half = len(frame.vpls) // 2
        assert abs(p[:half].sum() - 25) < 1e-9 and abs(p[half:].sum() - 25) < 1e-9
        assert np.all(keep[:25] < half) and np.all(keep[25:] >= half)
    finally:
        frame.close()


def test_importance_sets_at_equal_count_match_a_large_plain_set_with_less_noise():
    """Render level: 10 VPL seeds of 100 VPLs each, kept from 4 x as many candidates, against
    a plain reference of 20,000 VPLs: the mean within 4 standard errors (plus the large
    set's own 1 %), and less spread between seeds than 10 plain sets of 100 VPLs."""
    scene = sun_room(res=16)
    big = aic_cl.render(scene, vpls=20000).image.mean()
    imp = np.array([aic_cl.render(scene, vpls=100, vpl_seed=s, vpl_importance=4).image.mean() for s in range(10)])
    plain = np.array([aic_cl.render(scene, vpls=100, vpl_seed=s).image.mean() for s in range(10)])
    assert abs(imp.mean() - big) <= 4 * imp.std(ddof=1) / np.sqrt(10) + 0.01 * big, (imp.mean(), big)
    assert imp.std() < plain.std(), (imp.std(), plain.std())


def test_importance_keeps_the_count_and_records_it(tmp_path):
    scene = sun_room(res=16)
    r = aic_cl.render(scene, vpls=100, vpl_importance=4)
    st = r.stats["vpl_importance"]
    assert r.stats["vpls"] == 100 and st["kept"] == 100 and st["candidates"] == 400
    assert st["sample_points"] == SAMPLE_POINTS and st["sets"] == 1 and 0 < st["min_probability"] <= 1
    assert r.stats["features"]["vpl_importance"] == 4.0 and "vpl_importance" in r.stats["stages"]
    plain = aic_cl.render(scene, vpls=100)
    assert "vpl_importance" not in plain.stats and "vpl_importance" not in plain.stats["features"]
    assert "rounds" not in st
    prog = aic_cl.render(scene, "uniform", vpls=100, vpl_importance=2, consistent=True, spp=8, pass_spp=4)
    assert prog.stats["vpl_importance"]["sets"] == 2 and prog.stats["vpl_importance"]["kept"] == 200
    r3 = aic_cl.render(scene, vpls=100, vpl_importance=4, vpl_importance_rounds=3)
    st3 = r3.stats["vpl_importance"]
    assert st3["rounds"] == 3 and st3["kept"] == 100 and st3["sample_points"] == 3 * SAMPLE_POINTS
    assert r3.stats["vpls"] == 100 and np.isfinite(r3.image).all()


def test_bad_importance_settings_are_one_clear_error(capsys):
    for bad in (1.0, 0.5, -2, 65, float("nan")):
        with pytest.raises(SettingsError, match="vpl_importance"):
            RenderSettings(vpl_importance=bad)
    for bad in (0, 17, 2.5, True):
        with pytest.raises(SettingsError, match="vpl_importance_rounds"):
            RenderSettings(vpl_importance=4, vpl_importance_rounds=bad)
    with pytest.raises(SettingsError, match="vpl_importance_rounds needs vpl_importance"):
        RenderSettings(vpl_importance_rounds=2)
    with pytest.raises(SettingsError, match="more rounds than the 3 VPLs"):
        RenderSettings(vpls=3, vpl_importance=4, vpl_importance_rounds=4).resolve(sun_room(res=8))
    from aic_cl.cli import render_main
    assert render_main([aic_cl.bundled_scene(), "--vpl-importance", "1", "-q"]) == 2
    assert "vpl_importance" in capsys.readouterr().err
    assert render_main([aic_cl.bundled_scene(), "--vpl-importance-rounds", "2", "-q"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "vpl_importance_rounds needs vpl_importance" in err


def test_cli_vpl_importance_writes_its_record(tmp_path):
    from aic_cl.cli import render_main
    out = str(tmp_path / "cb.exr")
    assert render_main([aic_cl.bundled_scene(), "-o", out, "--width", "16", "--height", "16", "--vpls", "64",
                        "--vpl-importance", "3", "--vpl-importance-rounds", "2", "-q"]) == 0
    with open(str(tmp_path / "cb.json")) as fh:
        st = json.load(fh)
    assert st["vpls"] == 64 and st["vpl_importance"]["candidates"] == 192 and st["vpl_importance"]["rounds"] == 2


def test_spread_script_runs_and_counts_effective_vpls(tmp_path, capsys):
    """scripts/vpl_spread.py on the Cornell box (its own reference as the truth): a plain set
    and two rounds, every row with its errors and n_eff >= 1 (a lit pixel has one VPL at least)."""
    import importlib.util
    import os
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location("vpl_spread", os.path.join(here, "scripts", "vpl_spread.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    truth = str(tmp_path / "t.exr")
    aic_cl.write_image(truth, aic_cl.render(aic_cl.load_scene(aic_cl.bundled_scene()), width=16, height=16,
                                            vpls=64).image)
    out = str(tmp_path / "rows.json")
    assert mod.main([aic_cl.bundled_scene(), truth, "--width", "16", "--height", "16", "--vpls", "64",
                     "--rounds", "0,2", "--seeds", "0", "--stride", "2", "--box", "all=0:16,0:16", "--json", out]) == 0
    with open(out) as fh:
        rows = json.load(fh)
    assert [r["rounds"] for r in rows] == [0, 2]
    assert rows[0]["rmse"] < 1e-6 and abs(rows[0]["all"] - 1) < 1e-6  # the truth is the plain set's own image
    assert all(r["lit"] > 0 and r["n_eff_p10"] >= 1 - 1e-9 and r["vpls"] == 64 for r in rows)
    assert "n_eff median" in capsys.readouterr().out
