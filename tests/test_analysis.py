"""Threshold extraction (S5) on arrays and files: accuracy and robustness."""

import json
import subprocess
import sys

import numpy as np
import pytest

from snapbench.analysis.importers import ImportError_, load_record
from snapbench.analysis.thresholds import AnalysisError, analyze
from snapbench.mocks.physics import ActuatorModel, synthetic_curve

CLI = [sys.executable, "-m", "snapbench.cli"]
STEP = 2.0833


def record(cycles=3, step=STEP, noise=0.0, quant=0.0, seed=0, curve=None):
    a = ActuatorModel(curve or synthetic_curve(13.29, 4.28), mullins=0, viscous_kpa_s_per_ul=0)
    up = np.arange(0, 800, step)
    v = np.concatenate([np.concatenate([up, up[::-1]]) for _ in range(cycles)])
    p, _ = a.respond_volume(v, np.zeros(v.size))
    p = p + np.random.default_rng(seed).normal(0, noise, v.size) if noise else p
    if quant:
        p = np.round(p / quant) * quant
    return v, p


def check(r, tol_max=0.003, tol_min=0.01):
    assert r["p_max_kpa"] == pytest.approx(13.29, rel=tol_max)
    assert r["p_min_kpa"] == pytest.approx(4.28, rel=tol_min)
    assert r["isochoric"]["v_inflation_ul"] == pytest.approx(520, rel=0.02)
    assert r["isochoric"]["v_deflation_ul"] == pytest.approx(300, rel=0.02)


def test_clean_data():
    check(analyze(*record()))


def test_noise_and_quantisation():
    check(analyze(*record(noise=0.01, quant=0.0152)))


def test_flat_maximum():
    # a broad peak: 3x the volume scale of the default
    c = synthetic_curve(13.29, 4.28, v_pmax=480, v_up=700, v_pmin=650, v_down=400, v_end=1500)
    a = ActuatorModel(c, mullins=0, viscous_kpa_s_per_ul=0)
    up = np.arange(0, 1000, STEP)
    v = np.concatenate([up, up[::-1]])
    p, _ = a.respond_volume(v, np.zeros(v.size))
    r = analyze(v, np.round(p / 0.0152) * 0.0152)
    assert r["p_max_kpa"] == pytest.approx(13.29, rel=0.003)


def test_repeated_and_non_uniform_volumes():
    v, p = record(cycles=2)
    rng = np.random.default_rng(2)
    keep = np.sort(rng.choice(v.size, int(0.8 * v.size), replace=False))  # non-uniform steps
    v2, p2 = v[keep], p[keep]
    v2 = np.repeat(v2, 2)  # every volume twice
    p2 = np.repeat(p2, 2)
    check(analyze(v2, p2), tol_max=0.005)


def test_nans_are_dropped():
    v, p = record()
    p = p.copy()
    p[::37] = np.nan
    v = v.copy()
    v[5::53] = np.nan
    check(analyze(v, p))


def test_truncated_stroke():
    v, p = record(cycles=2)
    n = v.size // 2 + 100  # second inflation cut before its peak
    r = analyze(v[:n], p[:n])
    assert r["p_max_kpa"] == pytest.approx(13.29, rel=0.003)
    assert len(r["cycles"]) == 2 and r["cycles"][1]["p_max_kpa"] is None


def test_reversed_file_with_time_column():
    v, p = record()
    t = np.arange(v.size, dtype=float)
    check(analyze(v[::-1], p[::-1], t[::-1]))  # rows stored newest first


def test_several_snaps_in_a_stroke():
    v, p = record(cycles=1, curve=synthetic_curve(13.29, 4.28, folds=3))
    r = analyze(v, p, events=True)
    load = r["strokes"][0]
    assert load["direction"] == "loading"
    assert sum(e["kind"] == "isochoric" for e in load["events"]) == 3


def test_unusable_inputs():
    with pytest.raises(AnalysisError):
        analyze([1.0, 2.0], [1.0, 2.0])
    with pytest.raises(AnalysisError):
        analyze(np.ones(50), np.arange(50.0))  # volume never changes
    with pytest.raises(AnalysisError):
        analyze(np.full(50, np.nan), np.arange(50.0))


def write_csv(path, header, rows):
    path.write_text(header + "\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n")


def test_csv_units_are_converted(tmp_path):
    v, p = record(cycles=1)
    f = tmp_path / "a.csv"
    write_csv(f, "# Volume [mL],Pressure [Bar]", zip(v / 1000, p / 100))
    rec = load_record(f)
    assert rec["volume_ul"][-1] == pytest.approx(v[-1]) and rec["p_kpa"][10] == pytest.approx(p[10])
    g = tmp_path / "b.csv"
    write_csv(g, "volume_ul,pressure_kpa,time_s", zip(v, p, range(v.size)))
    assert load_record(g)["t_s"][3] == 3


@pytest.mark.parametrize("header,needle", [
    ("# Volume [mL],Force [N]", "no pressure column"),
    ("# Volume [gallon],Pressure [Bar]", "unknown unit"),
    ("# Volume,Pressure [Bar]", "has no unit"),
])
def test_csv_bad_headers(tmp_path, header, needle):
    f = tmp_path / "bad.csv"
    write_csv(f, header, [(1, 2)] * 10)
    with pytest.raises(ImportError_, match=needle):
        load_record(f)


def test_simulation_json(tmp_path):
    v, p = record(cycles=1)
    half = v.size // 2
    d = {"params": {"theta": 46, "units": {"p": "MPa", "v": "mm3"}},
         "p": {"infl": (p[:half] / 1000).tolist(), "defl": (p[half:] / 1000).tolist()},
         "v": {"infl": v[:half].tolist(), "defl": v[half:].tolist()},
         "t": {"infl": list(range(half)), "defl": list(range(half, v.size))}}
    f = tmp_path / "sim.json"
    f.write_text(json.dumps(d))
    rec = load_record(f)
    check(analyze(rec["volume_ul"], rec["p_kpa"], rec["t_s"]))


@pytest.mark.parametrize("content,name", [
    ("", "empty.csv"),
    ("volume_ul,pressure_kpa\n" + "nan,nan\n" * 20, "nan.csv"),
    ("volume_ul,pressure_kpa\n1,2\n", "short.csv"),
    ("{not json", "bad.json"),
])
def test_cli_bad_files_exit_2(tmp_path, content, name):
    f = tmp_path / name
    f.write_text(content)
    p = subprocess.run(CLI + ["analyze", str(f), "--json"], capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_cli_analyze_csv_events(tmp_path):
    v, p = record(cycles=2)
    f = tmp_path / "d.csv"
    write_csv(f, "volume_ul,pressure_kpa", zip(v, p))
    out = subprocess.run(CLI + ["analyze", str(f), "--events", "--json"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0
    d = json.loads(out.stdout)
    assert [s["direction"] for s in d["strokes"]] == ["loading", "unloading"] * 2
    kinds = {e["kind"] for s in d["strokes"] for e in s["events"]}
    assert kinds == {"isobaric", "isochoric"}
    assert set(d) >= {"p_max_kpa", "p_min_kpa", "p_max_std_kpa", "p_min_std_kpa", "dv_pmax_ul",
                      "dv_pmin_ul", "isochoric", "cycles", "strokes"}


def test_stroke_and_energy_of_isobaric_snaps():
    a = ActuatorModel(synthetic_curve(13.29, 4.28, stroke_mm=6.0), mullins=0,
                      viscous_kpa_s_per_ul=0)
    up = np.arange(0, 800, STEP)
    v = np.concatenate([up, up[::-1]])
    p, y = a.respond_volume(v, np.zeros(v.size))
    u = np.zeros(v.size)  # no elastic energy change: released energy is the fluid work p*ΔV
    r = analyze(v, p, y=y, allie=u)
    dv = r["dv_pmax_ul"]
    assert r["dy_pmax_mm"] == pytest.approx(6.0 + 0.002 * dv, rel=0.01)
    assert r["du_pmax"] == pytest.approx(13.29 * dv * 1e-3, rel=0.01)  # kPa * µL = mJ


def test_statistics_over_actuators(tmp_path):
    files = []
    for k, pmax in enumerate((13.0, 13.3, 13.6)):
        a = ActuatorModel(synthetic_curve(pmax, 4.28), mullins=0, viscous_kpa_s_per_ul=0)
        up = np.arange(0, 800, STEP)
        v = np.concatenate([up, up[::-1]] * 2)
        p, _ = a.respond_volume(v, np.zeros(v.size))
        f = tmp_path / f"a{k}.csv"
        write_csv(f, "volume_ul,pressure_kpa", zip(v, p))
        files.append(str(f))
    out = subprocess.run(CLI + ["analyze", *files, "--json"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert len(d["files"]) == 3
    o = d["over_actuators"]
    assert o["p_max_kpa"] == pytest.approx(13.3, rel=1e-3)
    assert o["p_max_std_kpa"] == pytest.approx(0.3, rel=0.01)


@pytest.mark.parametrize("folds,step,noise,quant,seed", [
    (1, STEP, 0.0, 0.0, 0), (1, STEP, 0.0035, 0.01526, 1), (1, 8.333, 0.03, 0.0, 2),
    (2, STEP, 0.01, 0.0, 3), (3, STEP, 0.0035, 0.01526, 4), (3, 4.0, 0.02, 0.0, 5),
])
def test_kernel_matches_the_scipy_reference(folds, step, noise, quant, seed):
    """Every event of every stroke, against find_peaks/polyfit/numpy masks (tests/oracles)."""
    from oracles import reference_stroke_events

    from snapbench.analysis import _scan
    from snapbench.analysis.thresholds import NOISE_SAMPLES, split_strokes

    v, p = record(cycles=3, step=step, noise=noise, quant=quant, seed=seed,
                  curve=synthetic_curve(13.29, 4.28, folds=folds))
    sigma, _ = _scan.record_scales(v, p, NOISE_SAMPLES)
    strokes = split_strokes(v, p)
    assert len(strokes) == 6
    n_events = 0
    for s in strokes:
        ref = reference_stroke_events(s.volume_ul, s.pressure_kpa, s.direction == "loading",
                                      sigma)
        got = [(e.kind, e.pressure_kpa, e.volume_ul,
                e.dv_ul if e.kind == "isobaric" else e.dp_kpa) for e in s.events]
        assert [g[0] for g in got] == [r[0] for r in ref]
        for g, r in zip(got, ref):
            assert g[1] == pytest.approx(r[1], rel=1e-9, abs=1e-9)
            assert g[2] == pytest.approx(r[2], rel=1e-9, abs=1e-9)
            assert (g[3] is None) == (r[3] is None)
            if r[3] is not None:
                assert g[3] == pytest.approx(r[3], rel=1e-7, abs=1e-7)
        n_events += len(got)
    assert n_events >= 6 * folds  # the comparison saw the snaps


def test_pieces_on_several_cores_give_the_single_pass_result(monkeypatch):
    import snapbench.analysis.thresholds as T

    v, p = record(cycles=40, noise=0.0035, quant=0.01526)
    one = T.analyze(v, p, events=True)
    monkeypatch.setattr(T, "PARALLEL_MIN", 1000)
    monkeypatch.setattr(T, "_workers", lambda: 3)
    assert T._pieces(v, 1e-6, 3)[0][0] == 0 and len(T._pieces(v, 1e-6, 3)) == 3
    assert T.analyze(v, p, events=True) == one


def test_non_finite_samples_anywhere_are_dropped():
    v, p = record(cycles=3)
    for where in (0, 100, 401, v.size - 1):
        for bad in (np.nan, np.inf):
            vv, pp = v.copy(), p.copy()
            vv[where] = bad
            check(analyze(vv, pp))
            vv, pp = v.copy(), p.copy()
            pp[where] = bad
            check(analyze(vv, pp))


@pytest.mark.parametrize("seed", range(40))
def test_kernel_matches_the_reference_on_random_wiggles(seed):
    """Random smooth signals have peaks of every prominence, some right at the threshold."""
    from oracles import reference_stroke_events

    from snapbench.analysis import _scan
    from snapbench.analysis.thresholds import NOISE_SAMPLES, split_strokes

    rng = np.random.default_rng(seed)
    n = int(rng.integers(40, 900))
    x = np.linspace(0, 1, n)
    wig = sum(rng.normal(0, 1 / (k + 1)) * np.sin(2 * np.pi * (k + 1) * x + rng.uniform(0, 6))
              for k in range(12))
    p = 5 + wig + rng.normal(0, rng.choice([0, 0.002, 0.02]), n)
    up = rng.choice([True, False])
    v = np.linspace(0, 800, n) if up else np.linspace(800, 0, n)
    (s,) = split_strokes(v, p)
    ref = reference_stroke_events(v, p, up, _scan.record_scales(v, p, NOISE_SAMPLES)[0])
    got = [(e.kind, e.pressure_kpa, e.volume_ul) for e in s.events]
    assert [g[0] for g in got] == [r[0] for r in ref]
    for g, r in zip(got, ref):
        assert g[1:] == pytest.approx(r[1:3], rel=1e-9, abs=1e-9)


def test_strokes_of_a_record_with_gaps_are_the_cleaned_record():
    from snapbench.analysis.thresholds import split_strokes

    v, p = record(cycles=2)
    v[100] = np.nan
    strokes = split_strokes(v, p)
    assert all(np.all(np.isfinite(s.volume_ul)) for s in strokes)
    for s in strokes:  # every event lies on its own stroke
        lo, hi = s.volume_ul.min(), s.volume_ul.max()
        assert all(lo <= e.volume_ul <= hi for e in s.events)


@pytest.mark.parametrize("sigma", [0.005, 0.01, 0.05])
def test_the_noise_scale_is_the_noise_put_in(sigma):
    """The record's noise scale, which sets every detection threshold, against a white noise
    level chosen here (not read back from the implementation): within 8 % (below ~0.005 kPa
    the curve's own second differences start to add to it)."""
    from snapbench.analysis import _scan
    from snapbench.analysis.thresholds import NOISE_SAMPLES

    v, p = record(cycles=10, noise=sigma, seed=4)
    est, span = _scan.record_scales(v, p, NOISE_SAMPLES)
    assert est == pytest.approx(sigma, rel=0.08)
    assert span == pytest.approx(v.max() - v.min())


def test_per_cycle_spread_is_the_sample_standard_deviation():
    """Five cycles whose p_max are set here (13.0 ... 13.4 kPa): the spread reported is their
    sample standard deviation (ddof = 1), 0.1581 kPa, not the population one (0.1414)."""
    maxima = [13.0, 13.1, 13.2, 13.3, 13.4]
    up = np.arange(0, 800, STEP)
    vs, ps = [], []
    for pmax in maxima:
        a = ActuatorModel(synthetic_curve(pmax, 4.28), mullins=0, viscous_kpa_s_per_ul=0)
        v = np.concatenate([up, up[::-1]])
        vs.append(v)
        ps.append(a.respond_volume(v, np.zeros(v.size))[0])
    r = analyze(np.concatenate(vs), np.concatenate(ps))
    assert [c["p_max_kpa"] for c in r["cycles"]] == pytest.approx(maxima, rel=2e-4)
    assert r["p_max_std_kpa"] == pytest.approx(np.std(maxima, ddof=1), rel=2e-3)
    assert r["p_max_kpa"] == pytest.approx(13.2, rel=2e-4)


def test_cycle_average_spread_is_the_sample_standard_deviation():
    from snapbench.analysis.cycles import cycle_average

    v = np.tile(np.array([1.0, 2.0, 3.0]), 3)
    p = np.array([1.0, 2.0, 3.0, 1.2, 2.2, 3.2, 1.4, 2.4, 3.4])
    stroke = np.repeat([0, 2, 4], 3)
    out = cycle_average(v, p, stroke, np.ones(9, int))["loading"]
    assert out["p_kpa"] == pytest.approx([1.2, 2.2, 3.2])
    assert out["p_std_kpa"] == pytest.approx([0.2, 0.2, 0.2])  # ddof = 1 of (x, x+.2, x+.4)


@pytest.mark.parametrize("line,needle", [
    ("1e30,4.0,10", "line 12: volume 1e+30 µL, beyond the 50 mL syringe"),
    ("100,-600,10", "line 12: pressure -600 kPa, beyond the transducer's span (±500 kPa)"),
    ("100,4.0,9", "line 12: time 9 s does not follow 9 s"),
])
def test_a_csv_value_the_rig_cannot_record_is_refused_in_one_line(tmp_path, line, needle):
    """One volume of 1e30 µL among a good record once gave exit 0, '(1 cycles)' and p_min
    0.004 kPa: a value beyond what the rig records (its syringe, its transducer's span, a
    clock that runs forward) is a wrong unit or junk, refused naming its line."""
    v, p = record(cycles=2)
    rows = [f"{a},{b},{i}" for i, (a, b) in enumerate(zip(v, p))]
    rows[10] = line
    f = tmp_path / "d.csv"
    f.write_text("volume_ul,pressure_kpa,time_s\n" + "\n".join(rows) + "\n")
    p = subprocess.run(CLI + ["analyze", str(f)], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and needle in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and not p.stdout


def test_dropped_csv_rows_are_counted(tmp_path):
    """Empty, text, NaN and infinite cells drop their rows, and the output says how many."""
    v, p = record(cycles=2)
    rows = [f"{a},{b}" for a, b in zip(v, p)]
    for k, bad in ((10, "nan,4"), (20, "x,y"), (30, "inf,3"), (40, ",")):
        rows[k] = bad
    f = tmp_path / "d.csv"
    f.write_text("volume_ul,pressure_kpa\n" + "\n".join(rows) + "\n")
    q = subprocess.run(CLI + ["analyze", str(f), "--json"], capture_output=True, text=True,
                       timeout=60)
    assert q.returncode == 0, q.stderr
    assert json.loads(q.stdout)["dropped_rows"] == 4
    assert f"4 of {len(rows)} rows dropped" in q.stderr and "the first on line 12" in q.stderr


def test_analyze_says_a_run_is_unfinished(tmp_path):
    """A run whose writer is still at it (or died) is analysed as far as it goes, and said to
    be unfinished; a finished one is not."""
    import shutil
    import signal
    import time

    import crash

    out = tmp_path / "r.h5"
    proc = subprocess.Popen(CLI + ["run", "pv", "--out", str(out), "--yes"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        while proc.poll() is None and (not out.exists() or crash._state(out)[0]
                                       < crash.ROWS_PRECONDITION + 2000):
            time.sleep(0.002)
        proc.send_signal(signal.SIGSTOP)  # still being written, as far as a reader can tell
        live = tmp_path / "copy.h5"
        shutil.copy(out, live)
        q = subprocess.run(CLI + ["analyze", str(out), "--json"], capture_output=True,
                           text=True, timeout=60)
        assert q.returncode == 0, q.stderr
        assert "is unfinished (running: still being written)" in q.stderr
        assert json.loads(q.stdout)["p_max_kpa"] > 0  # what it holds so far
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    q = subprocess.run(CLI + ["analyze", str(live)], capture_output=True, text=True, timeout=60)
    assert "is unfinished (running: its writer stopped without closing it" in q.stderr
    done = tmp_path / "done.h5"
    assert subprocess.run(CLI + ["run", "pv", "--out", str(done), "--yes", "--cycles", "1"],
                          capture_output=True).returncode == 0
    q = subprocess.run(CLI + ["analyze", str(done)], capture_output=True, text=True, timeout=60)
    assert q.returncode == 0 and "unfinished" not in q.stderr
