"""The calibrated chart (#27): measurements from the catalog, the discrepancy's fit, CAL.json,
the calibrated chart in the design tools, what to mould next, and the demo's two rounds."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from shared import DEMO, PAPER_LOOP, demo_of, shared_run
from snapbench.design import closedloop as cl
from snapbench.design.calibration import (MIN_SEPARATION, Calibration, CalibrationError,
                                          calibrate, loo_z, measurements, suggest)
from snapbench.design.chart import Chart
from snapbench.mocks.worlds import world

CLI = [sys.executable, "-m", "snapbench.cli"]
ODE_SMAX = ["G4", "A4", "D4", "B4", "C5", "D5"]
ODE_SMIN = ["D4", "G4", "A4", "B4", "C5", "D5"]


def run(*args, cwd=None, timeout=600):
    return subprocess.run(CLI + [str(a) for a in args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


@pytest.fixture(scope="module")
def chart():
    return Chart.load()


def row(chart, theta, ts, *, p_max=None, p_min=None, sd=0.03, g=701.0, batch="B1",
        material="pdms", path=None, slope=True, cycles=3, **act):
    """A catalog row (records/catalog.py's columns) of a finished PV run of an actuator with
    these true thresholds (default: the chart's), as the catalog holds it."""
    p_max = g * float(chart.value("p_max", theta, ts)) if p_max is None else p_max
    p_min = g * float(chart.value("p_min", theta, ts)) if p_min is None else p_min
    meta = {"id": act.pop("id", f"a{theta:.2f}-{ts:.4f}"), "theta_s_deg": theta,
            "t_s_mm": ts * 10.0, "r_o_mm": 10.0, "r_i_mm": 2.0, "material": material,
            "G_kpa": act.pop("G_kpa", None), "batch": batch, "tags": {}}
    s0 = float(chart.value("slope0", theta, ts))
    return {"path": path or f"/runs/{meta['id']}.h5", "protocol": "pv", "state": "ok",
            "status": "complete", "actuator": json.dumps(meta), "p_max_kpa": p_max,
            "p_min_kpa": p_min, "p_max_std_kpa": sd, "p_min_std_kpa": sd, "cycles": cycles,
            "slope_kpa_per_ul": s0 * g / 1000.0 if slope else None,
            "slope_sd_kpa_per_ul": 1e-4 if slope else None}


def grid_rows(chart, n=4, truth=None, **kw):
    out = []
    for th in np.linspace(24, 50, n):
        for ts in np.linspace(0.09, 0.18, n):
            if not np.isfinite(chart.value("p_min", th, ts)):
                continue
            if truth is not None:
                a, b = truth(th, ts)
                kw.update(p_max=701.0 * a, p_min=701.0 * b)
            out.append(row(chart, float(th), float(ts), **kw))
    return out


# --- measurements ------------------------------------------------------------------------


def test_each_runs_g_is_the_stated_one_else_its_batchs_median_slope(chart):
    rows = [row(chart, 40, 0.12, id="a", G_kpa=650.0, batch="S"),
            row(chart, 30, 0.14, id="b", g=690.0, batch="M"),
            row(chart, 35, 0.15, id="c", g=700.0, batch="M"),
            row(chart, 45, 0.13, id="d", g=760.0, batch="M"),
            row(chart, 42, 0.11, id="e", slope=False, batch=None)]
    ms, skipped = measurements(rows, chart)
    by = {m.id: m for m in ms}
    assert by["a"].g_source == "stated" and by["a"].g_kpa == 650.0
    # the batch's median of its slope estimates, the same for each of its actuators
    for k in "bcd":
        assert by[k].g_source == "batch slope" and by[k].g_kpa == pytest.approx(700.0, rel=1e-6)
    assert by["d"].slope_g_kpa == pytest.approx(760.0, rel=1e-6)  # its own: a diagnostic
    assert by["e"].g_source == "nominal" and by["e"].g_kpa == 701.0
    assert by["b"].p_max_over_g == pytest.approx(rows[1]["p_max_kpa"] / 700.0)
    # the casting scatter enters the variance: a batch that scatters more weighs less
    wide = [row(chart, 30, 0.14, id="b", g=600.0, batch="M"), rows[2],
            row(chart, 45, 0.13, id="d", g=820.0, batch="M")]
    mw = {m.id: m for m in measurements(wide, chart)[0]}
    assert mw["c"].p_max_var > by["c"].p_max_var
    assert skipped == {}


def test_runs_without_what_the_calibration_needs_are_skipped_and_counted(chart):
    ok = row(chart, 40, 0.12)
    unknown = dict(ok, actuator=json.dumps({"id": "unknown"}))
    other_ri = dict(ok, actuator=json.dumps({**json.loads(ok["actuator"]), "r_i_mm": 3.0}))
    off = row(chart, 40, 0.12, id="off")
    off["actuator"] = json.dumps({**json.loads(off["actuator"]), "theta_s_deg": 20.5,
                                  "t_s_mm": 1.95})
    assert not np.isfinite(chart.value("p_max", 20.5, 0.195))
    rows = [ok, unknown, other_ri, off, dict(ok, protocol="fatigue"), dict(ok, state="damaged"),
            dict(ok, p_min_kpa=None)]
    ms, skipped = measurements(rows, chart)
    assert len(ms) == 1
    assert sum(skipped.values()) == 6
    assert skipped["actuator unknown (no --actuator geometry)"] == 1
    assert skipped["not the chart's family (r_i/r_o is not 0.2)"] == 1
    assert skipped["outside the chart's region"] == 1


# --- the fit -----------------------------------------------------------------------------


def test_calibrating_where_the_truth_is_the_chart_finds_no_discrepancy(tmp_path,
                                                                      tmp_path_factory):
    """The default demo (truth = the chart; the README's `./dev demo`, shared with the
    closed-loop tests) measures its six castings; calibrated on them (`runs index`, `design
    calibrate`), the chart's calibrated mean is within one of its own standard deviations of
    the model's at every raster point of CAL.json, the chart alone is consistent with the
    measurements (chi^2), and the discrepancy's fitted amplitude is its floor (the least the
    bounds allow: no discrepancy is seen)."""
    from snapbench.design.calibration import AMPLITUDE_BOUNDS

    p = shared_run(tmp_path_factory, DEMO)
    assert p.returncode == 0, p.stderr[-400:]
    folder, _ = demo_of(p)
    cat, out = tmp_path / "c.sqlite", tmp_path / "cal.json"
    assert run("runs", "index", folder, "--catalog", cat).returncode == 0
    doc = json.loads(run("design", "calibrate", "--catalog", cat, "--out", out, "--json").stdout)
    assert doc["measurements"] == 6
    cal = json.loads(out.read_text())["materials"]["pdms"]
    chart = Chart.load()
    for q in ("p_max", "p_min"):
        r = cal[q]["raster"]
        T, S = np.meshgrid(r["theta_deg"], r["ts_over_ro"])
        mean = np.array([[np.nan if x is None else x for x in row] for row in r["mean"]])
        sd = np.array([[np.nan if x is None else x for x in row] for row in r["sd"]])
        ok = np.isfinite(mean)
        assert ok.sum() > 5000
        assert np.all(np.abs(mean - chart.value(q, T, S))[ok] <= sd[ok]), q
        assert doc["materials"]["pdms"][q]["p_value"] > 0.01, q
        assert cal[q]["amplitude"] ** 2 == pytest.approx(AMPLITUDE_BOUNDS[0], rel=0.05), q


def test_the_discrepancy_is_fitted_with_each_measurements_variance(chart):
    """16 noisy measurements of the chart itself, each with the cycles' spread its run
    reports: the calibrated chart's 90 % intervals hold the truth (no discrepancy) over most
    of the raster (one draw of a correlated field: 88 % here) and at 80 % of the measured
    geometries themselves. A fit that ignored the variances chases the noise there and claims
    to know it (coverage 67-80 % of the raster, 0 % at the measured geometries)."""
    rng = np.random.default_rng(4)
    rows = []
    for r in grid_rows(chart, 4):
        sd = 0.3  # kPa, each cycle; the mean of 3 has sd/sqrt(3)
        r.update(p_max_kpa=r["p_max_kpa"] + rng.normal(0, sd / math.sqrt(3)),
                 p_min_kpa=r["p_min_kpa"] + rng.normal(0, sd / math.sqrt(3)),
                 p_max_std_kpa=sd, p_min_std_kpa=sd)
        rows.append(r)
    cal = calibrate(rows, chart)
    cc = cal.chart(chart)
    T, S, _ = chart.field("p_max", 61)
    th = [m.theta_deg for m in cal.measurements]
    ts = [m.ts_over_ro for m in cal.measurements]
    for q in ("p_max", "p_min"):
        d = np.abs(cc.value(q, T, S) - chart.value(q, T, S))
        sd = cc.sd(q, T, S)
        ok = np.isfinite(d)
        assert np.mean(d[ok] <= 1.645 * sd[ok]) >= 0.85, q
        dm = np.abs(cc.value(q, th, ts) - chart.value(q, th, ts))
        assert np.mean(dm <= 1.645 * cc.sd(q, th, ts)) >= 0.8, q
        assert cal.fields["pdms"][q].p_value > 0.01, q


def test_one_gross_outlier_bends_the_chart_around_itself_not_across_it(chart):
    """16 measurements of the truth (the chart), one of them 0.02 G off in p_min: far from it
    (half the domain away) the calibrated chart keeps to the truth, and the outlier is the
    least consistent measurement by its leave-one-out residual."""
    rows = grid_rows(chart, 4)
    k = len(rows) // 2
    bad = rows[k]
    bad["p_min_kpa"] += 0.02 * 701.0
    cal = calibrate(rows, chart)
    cc = cal.chart(chart)
    a = json.loads(bad["actuator"])
    u0, v0 = chart.normalise(a["theta_s_deg"], a["t_s_mm"] / 10.0)
    T, S, Z = chart.field("p_min", 61)
    U, V = chart.normalise(T, S)
    far = (np.hypot(U - u0, V - v0) > 0.5) & np.isfinite(Z)
    assert far.sum() > 100
    assert np.max(np.abs(cc.value("p_min", T, S)[far] - Z[far])) < 0.002
    z = loo_z(cal.fields["pdms"]["p_min"])
    assert int(np.argmax(np.abs(z))) == k and abs(z[k]) > 4


def test_the_calibrated_chart_recovers_a_smooth_discrepancy_with_honest_intervals(chart):
    """In the paper world, 16 measurements over the chart: at 30 held-out geometries in their
    hull the calibrated p_min/G is within 0.003 G at most of them, and its 90 % intervals
    cover at least 80 % of them (the model's chart is off by far more)."""
    w = world("paper")

    def truth(th, ts):
        a, b = w.thresholds(chart, th, ts)
        return float(a), float(b)

    cal = calibrate(grid_rows(chart, 4, truth=truth), chart)
    cc = cal.chart(chart)
    rng = np.random.default_rng(1)
    pts = []
    while len(pts) < 30:
        th, ts = rng.uniform(24, 50), rng.uniform(0.09, 0.18)
        if np.isfinite(chart.value("p_min", th, ts)):
            pts.append((th, ts))
    th, ts = np.array(pts).T
    true = w.thresholds(chart, th, ts)[1]
    err = np.abs(cc.value("p_min", th, ts) - true)
    model = np.abs(chart.value("p_min", th, ts) - true)
    assert np.median(model) > 0.005
    assert np.sum(err <= 0.003) >= 24
    assert np.sum(err <= 1.645 * cc.sd("p_min", th, ts)) >= 24


def test_cal_json_round_trips_and_predicts_what_it_stores(chart, tmp_path):
    cal = calibrate(grid_rows(chart, 3), chart)
    doc = cal.save(chart, tmp_path / "c.json")
    back = Calibration.load(tmp_path / "c.json").chart(chart)
    r = doc["materials"]["pdms"]["p_min"]["raster"]
    T, S = np.meshgrid(r["theta_deg"], r["ts_over_ro"])
    mean = np.array([[np.nan if x is None else x for x in row] for row in r["mean"]])
    ok = np.isfinite(mean)
    assert np.allclose(back.value("p_min", T, S)[ok], mean[ok], atol=1e-8)
    assert np.array_equal(np.isfinite(back.value("p_min", T, S)), ok)


def test_a_calibration_is_refused_with_another_study(chart, tmp_path):
    cal = calibrate(grid_rows(chart, 3), chart)
    cal.save(chart, tmp_path / "c.json")
    other = tmp_path / "other.json"
    data = json.loads(open(chart.path).read())
    data["provenance"]["note"] = "another study"
    other.write_text(json.dumps(data))
    p = run("design", "query", "--theta", 40, "--ts-ratio", 0.12, "--calibration",
            tmp_path / "c.json", "--study", other)
    assert p.returncode == 2 and "fitted on the study" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    with pytest.raises(CalibrationError):
        Calibration.load(tmp_path / "c.json").chart(Chart.load(other))


@pytest.mark.parametrize("text", ["", "[]", '{"format": "snapbench-calibration"}',
                                  '{"format": "snapbench-calibration", "version": 1, "study": '
                                  '{"sha256": "x"}, "materials": {"pdms": {"p_max": {}}}}',
                                  "\x00\xff"])
def test_a_damaged_calibration_is_one_line_and_exit_2(tmp_path, text):
    f = tmp_path / "c.json"
    f.write_bytes(text.encode("latin-1"))
    p = run("design", "query", "--theta", 40, "--ts-ratio", 0.12, "--calibration", f)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_query_prints_the_contract(chart, tmp_path):
    p = run("design", "query", "--theta", 40, "--ts-ratio", 0.12, "--json")
    d = json.loads(p.stdout)
    assert set(d) == {"p_max_over_g", "p_min_over_g", "p_max_over_g_sd", "p_min_over_g_sd",
                      "calibrated"}
    assert d["calibrated"] is False and d["p_min_over_g_sd"] == 0
    assert d["p_max_over_g"] == pytest.approx(float(chart.value("p_max", 40, 0.12)))
    calibrate(grid_rows(chart, 3), chart).save(chart, tmp_path / "c.json")
    d = json.loads(run("design", "query", "--theta", 40, "--ts-ratio", 0.12, "--json",
                       "--calibration", tmp_path / "c.json").stdout)
    assert d["calibrated"] is True and d["p_min_over_g_sd"] > 0
    p = run("design", "query", "--theta", 20.5, "--ts-ratio", 0.195)
    assert p.returncode == 2 and "outside the chart's region" in p.stderr


# --- the design tools on a calibrated chart ---------------------------------------------------


def test_the_calibrated_variance_enters_the_placements_scatter(chart):
    cc = calibrate(grid_rows(chart, 3), chart).chart(chart)
    th, ts = np.array([30.0, 45.0]), np.array([0.12, 0.15])
    tol = cl.Tolerances()
    a = cl.spread(chart, th, ts, 701.0, 10.0, tol, "p_min")
    b = cl.spread(cc, th, ts, 701.0, 10.0, tol, "p_min")
    own = 701.0 * cc.sd("p_min", th, ts)
    assert np.all(own > 0)
    # the same chart values with the calibration's own variance added in quadrature
    base = cl.spread(cc, th, ts, 701.0, 10.0, tol, "p_min", np.zeros(2))
    assert np.allclose(b, np.hypot(base, own))
    assert np.all(b > a * 0.999)


def test_refine_matches_the_model_plus_the_discrepancy(chart):
    from snapbench.design import refine

    cc = calibrate(grid_rows(chart, 3), chart).chart(chart)
    d = cc.design(40.0, 0.12, 10.0)
    job = refine._job(cc, d, (0.03, 0.005), None, {})
    model = job[4]
    assert isinstance(model, refine.Corrected)
    stub = refine.Corrected(lambda t, s: (0.02, None), model.delta)
    dm = float(cc.discrepancy.predict("p_max", 40.0, 0.12))
    assert stub(40.0, 0.12) == pytest.approx((0.02 + dm, None))
    import pickle

    assert pickle.loads(pickle.dumps(model.delta))(40.0, 0.12) == pytest.approx(
        model.delta(40.0, 0.12))


# --- suggestions -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def placed(chart):
    """The chart's robust placement of Ode to Joy, each actuator moved to the nearest point of
    the suggestions' raster and measured there in the paper world with 1 kPa of cycle spread:
    re-measuring one of them is then among the most useful measurements of all."""
    from snapbench.design.calibration import SUGGEST_RASTER

    acts = cl.robust_placement(chart, ODE_SMAX, ODE_SMIN, 701.0, 10.0, cl.Tolerances())
    th_ax = np.linspace(chart.theta_axis[0], chart.theta_axis[-1], SUGGEST_RASTER)
    ts_ax = np.linspace(chart.ts_axis[0], chart.ts_axis[-1], SUGGEST_RASTER)
    w = world("paper")
    rows = []
    for a in acts:
        th = float(th_ax[np.argmin(abs(th_ax - a.theta_deg))])
        ts = float(ts_ax[np.argmin(abs(ts_ax - a.ts_over_ro))])
        pm, pn = w.thresholds(chart, th, ts)
        rows.append(row(chart, th, ts, p_max=701 * float(pm), p_min=701 * float(pn), sd=1.0,
                        id=a.name))
    return rows


def test_suggestions_are_never_a_measured_geometry(chart):
    """A design whose actuators all sit at (35 deg, 0.12), and every point of the suggestions'
    raster around them measured but three: the suggestions are those three, never a measured
    geometry (with the exclusion taken out the test was seen to fail: measured points come
    back), and none closer than MIN_SEPARATION to another."""
    from snapbench.design.calibration import SUGGEST_RASTER, neighbourhood
    from snapbench.design.demonstrator import Actuator

    acts = [Actuator(n, 0.0, 0.0, 35.0 + 0.01 * i, 0.12) for i, n in enumerate(ODE_SMAX)]
    dsg = {"acts": acts, "s_max": ODE_SMAX, "s_min": ODE_SMIN, "g_kpa": 701.0,
           "tol": cl.Tolerances(), "gap_kpa": cl.PLAY_GAP_KPA, "supply_kpa": 60.0}
    T, S, Z = chart.field("p_min", SUGGEST_RASTER)
    box = neighbourhood(acts, T, S) & np.isfinite(Z)
    pts = np.column_stack([T[box], S[box]])
    keep = [len(pts) // 5, len(pts) // 2, 4 * len(pts) // 5]
    rows = [row(chart, float(t), float(v), id=f"m{i}", sd=0.3)
            for i, (t, v) in enumerate(pts) if i not in keep]
    cc = calibrate(rows, chart).chart(chart)
    got = suggest(cc, 6, design=dsg)
    assert sorted((round(x.theta_deg, 6), round(x.ts_over_ro, 6)) for x in got) == sorted(
        (round(float(pts[i, 0]), 6), round(float(pts[i, 1]), 6)) for i in keep)
    assert all(x.gain > 0 for x in got)


def test_suggestions_with_a_melody_lie_where_its_redesign_will(chart, placed):
    """Measured in the paper world where the chart put Ode to Joy's design: the suggestions
    keep away from the measured geometries and from one another, lie within the
    neighbourhood of the redesign on the calibrated chart, and each raises its expected
    yield."""
    from snapbench.design.calibration import neighbourhood

    cc = calibrate(placed, chart).chart(chart)
    dsg = {"acts": cl.robust_placement(cc, ODE_SMAX, ODE_SMIN, 701.0, 10.0, cl.Tolerances()),
           "s_max": ODE_SMAX, "s_min": ODE_SMIN, "g_kpa": 701.0, "tol": cl.Tolerances(),
           "gap_kpa": cl.PLAY_GAP_KPA, "supply_kpa": 60.0}
    measured = np.column_stack(chart.normalise([m.theta_deg for m in cc.measured],
                                               [m.ts_over_ro for m in cc.measured]))
    s = suggest(cc, 6, design=dsg)
    assert len(s) == 6
    got = np.column_stack(chart.normalise([x.theta_deg for x in s], [x.ts_over_ro for x in s]))
    d = np.hypot(*(got[:, None, :] - measured[None, :, :]).transpose(2, 0, 1))
    assert d.min() >= MIN_SEPARATION
    dd = np.hypot(*(got[:, None, :] - got[None, :, :]).transpose(2, 0, 1))
    assert dd[~np.eye(6, dtype=bool)].min() >= MIN_SEPARATION
    assert all(x.gain > 0 for x in s)
    assert all(neighbourhood(dsg["acts"], x.theta_deg, x.ts_over_ro) for x in s)
    assert s[0].yield_before <= s[0].yield_after <= s[-1].yield_after <= 1


def test_a_melodys_first_suggestion_is_the_one_that_most_raises_its_yield(chart, placed,
                                                                          monkeypatch):
    """With a design, the first suggestion is the measurement that raises the design's
    expected yield most (the issue's "most raise the design's expected yield"): more than
    the one that would most lower the chart's mean sd there, which is what is left when the
    yield's criterion is switched off."""
    from snapbench.design import calibration as C

    cc = calibrate(placed, chart).chart(chart)
    dsg = {"acts": cl.robust_placement(cc, ODE_SMAX, ODE_SMIN, 701.0, 10.0, cl.Tolerances()),
           "s_max": ODE_SMAX, "s_min": ODE_SMIN, "g_kpa": 701.0, "tol": cl.Tolerances(),
           "gap_kpa": cl.PLAY_GAP_KPA, "supply_kpa": 60.0}
    first = suggest(cc, 1, design=dsg)[0]
    monkeypatch.setattr(C, "YIELD_RESOLUTION", math.inf)
    by_sd = suggest(cc, 1, design=dsg)[0]
    assert first.yield_after - first.yield_before > by_sd.yield_after - by_sd.yield_before
    assert by_sd.after <= first.after  # and the sd criterion, alone, is what it says


def test_suggestions_without_a_melody_reduce_the_largest_uncertainty_first(chart, placed):
    cc = calibrate(placed, chart).chart(chart)
    s = suggest(cc, 4)
    gains = [x.gain for x in s]
    assert all(g > 0 for g in gains) and gains[0] == max(gains)
    assert all(a.after == pytest.approx(b.before) for a, b in zip(s, s[1:]))
    # the first goes where the chart is least certain: its sd there is near the largest
    T, S, _ = chart.field("p_min", 41)
    sd = cc.sd("p_min", T, S)
    assert float(cc.sd("p_min", s[0].theta_deg, s[0].ts_over_ro)) > np.nanquantile(sd, 0.8)


# --- the bench's chain: run files, catalog, CAL.json -------------------------------------------


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    """Four PV runs in the paper world at the published points and one without an actuator,
    indexed by `run ... --catalog`."""
    d = tmp_path_factory.mktemp("bench")
    cat = d / "cat.sqlite"
    for i, (th, ts) in enumerate([(46.0, 0.144), (37.8, 0.118), (39.7, 0.066), (50.5, 0.111)]):
        p = run("run", "pv", "--out", d / f"r{i}.h5", "--yes", "--world", "paper", "--cycles",
                2, "--catalog", cat, "--actuator",
                f"id=P{i} theta={th} ts={ts * 10:.4f}mm ro=10mm material=pdms batch=B1",
                timeout=300)
        assert p.returncode == 0, p.stderr
    p = run("run", "pv", "--out", d / "anon.h5", "--yes", "--cycles", 1, "--catalog", cat,
            timeout=300)
    assert p.returncode == 0, p.stderr
    return d, cat


def test_calibrate_uses_every_finished_run_of_the_catalog(bench):
    d, cat = bench
    p = run("design", "calibrate", "--catalog", cat, "--out", d / "cal.json", "--json")
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    assert doc["measurements"] == 4 and doc["out"] == str(d / "cal.json")
    assert doc["skipped"] == {"actuator unknown (no --actuator geometry)": 1}
    cal = json.loads((d / "cal.json").read_text())
    got = {m["id"]: m for m in cal["materials"]["pdms"]["measurements"]}
    assert set(got) == {"P0", "P1", "P2", "P3"}
    # at the published points the measured p/G is the paper's (the world's), within 0.001 G
    assert got["P0"]["p_min_over_g"] == pytest.approx(0.0163, abs=0.001)
    assert got["P1"]["p_max_over_g"] == pytest.approx(0.024, abs=0.001)
    text = run("design", "calibrate", "--catalog", cat, "--out", d / "cal2.json").stdout
    assert "4 measured actuators" in text and "1 actuator unknown" in text


def test_the_simulated_truth_is_never_read(bench, tmp_path):
    """Strip every run file's `simulated` attribute (what only the simulated rig knows),
    index again: the same CAL.json, byte for byte."""
    d, _ = bench
    w = tmp_path / "runs"
    shutil.copytree(d, w, ignore=shutil.ignore_patterns("*.sqlite*", "*.json", "*.lock"))
    for name in ("a", "b"):
        if name == "b":
            for f in w.glob("*.h5"):
                with h5py.File(f, "a") as h:
                    if "simulated" in h.attrs:
                        del h.attrs["simulated"]
                    assert "simulated" not in h.attrs
        cat = tmp_path / f"{name}.sqlite"
        assert run("runs", "index", w, "--catalog", cat).returncode == 0
        p = run("design", "calibrate", "--catalog", cat, "--out", tmp_path / f"{name}.json")
        assert p.returncode == 0, p.stderr
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()


def test_the_design_tools_take_the_calibration(bench, tmp_path):
    d, cat = bench
    cal = tmp_path / "cal.json"
    assert run("design", "calibrate", "--catalog", cat, "--out", cal).returncode == 0
    p = run("design", "chart", "--out", tmp_path / "c.png", "--calibration", cal)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "c.png").stat().st_size > 10_000
    p = run("design", "invert", "--pmax", "20kPa", "--pmin", "8kPa", "--g", "701kPa",
            "--calibration", cal, "--json")
    assert p.returncode == 0, p.stderr
    cc = Calibration.load(cal).chart(Chart.load())
    for dsg in json.loads(p.stdout)["designs"]:
        th, ts = dsg["theta_deg"], dsg["ts_over_ro"]
        assert 701 * float(cc.value("p_max", th, ts)) == pytest.approx(20.0, rel=0.02)
        assert 701 * float(cc.value("p_min", th, ts)) == pytest.approx(8.0, rel=0.03)
    p = run("design", "actuators", "--melody", "ode-to-joy", "--calibration", cal, "--json")
    assert p.returncode in (0, 2), p.stderr
    p = run("design", "calibrate", "--catalog", cat, "--out", tmp_path / "s.json", "--suggest",
            3, "--melody", "ode-to-joy", "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)["suggest"]
    assert s["objective"] == "design" and len(s["suggestions"]) == 3
    assert len(s["design"]) == 6


def test_demo_in_the_paper_world_calibrates_and_plays_in_its_second_round(tmp_path,
                                                                          tmp_path_factory):
    """The README's calibration loop, `demo --world paper` (2 PV cycles an actuator), run once
    for this test and the README's (tests/shared.py)."""
    p = shared_run(tmp_path_factory, PAPER_LOOP)
    D, doc = demo_of(p)
    assert D == p.folder / "loop"
    assert [r["round"] for r in doc["rounds"]] == [1, 2]
    r1, r2 = doc["rounds"]
    assert r1["calibrated"] is False and r2["calibrated"] is True
    assert r2["calibration"] == str(Path("loop") / "calibration-1.json")
    assert r2["correct"] and doc["correct"] and p.returncode == 0
    assert doc["yield"]["robust"] == r2["yield"] and r2["yield"][0] >= 0.95
    assert set(json.loads((D / "calibration-1.json").read_text())["materials"]) == {"pdms"}
    assert (D / "round-1" / "report.html").exists()
    page = (D / "report.html").read_text()
    assert "Rounds: design, build, measure, calibrate" in page and "round-1/report.html" in page
    # the second round's castings are measured by the bench's metadata, a batch of their own
    assert {a["record"]["batch"] for a in doc["actuators"]} == {"demo-0-r2"}
    # that calibration given to a one-round demo: designed on it from the start, it plays
    p = run("demo", "--world", "paper", "--rounds", 1, "--calibration",
            D / "calibration-1.json", "--yield", 0, "--out", tmp_path / "E",
            "--json", timeout=900)
    one = json.loads(p.stdout)
    assert p.returncode == 0 and one["correct"] and one["rounds"][0]["calibrated"]
    assert one["designs"]["robust"] == doc["designs"]["robust"]
