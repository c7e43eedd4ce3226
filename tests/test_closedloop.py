"""The closed loop (#10): `snapbench demo` from a melody to a verified performance on the
simulated rig; the yield Monte Carlo and its verdicts; the robust placement against the
paper's rules on the same draws."""

from __future__ import annotations

import itertools
import json
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from shared import DEMO, demo_of, shared_run
from snapbench.design import closedloop as cl
from snapbench.design.chart import Chart
from snapbench.design.sequence import solver
from snapbench.design.sequence.melodies import BUILTIN, write_midi

CLI = [sys.executable, "-m", "snapbench.cli"]
ODE = BUILTIN["ode-to-joy"]


def run(*args, cwd=None, timeout=600):
    return subprocess.run(CLI + list(args), capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL, cwd=cwd)


@pytest.fixture(scope="module")
def chart():
    return Chart.load()


@pytest.fixture(scope="module")
def ode():
    return solver.solve(ODE, max_solutions=1).solutions[0]


@pytest.fixture(scope="module")
def placements(chart, ode):
    tol = cl.Tolerances()
    rules, _, _ = cl.rules_placement(chart, ode.s_max, ode.s_min, 701.0, inset=tol.reach(10.0))
    robust = cl.robust_placement(chart, ode.s_max, ode.s_min, 701.0, 10.0, tol)
    return {"rules": rules, "robust": robust}


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """`snapbench demo` with the defaults (Ode to Joy, robust placement, a build with the
    default scatter, seed 0, 1000 builds of yield): the README's `./dev demo`, run once for
    both (tests/shared.py). (the demo's working directory, its document, its stderr)."""
    r = shared_run(tmp_path_factory, DEMO)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    folder, doc = demo_of(r)
    assert (r.folder / doc["report"]).parent == folder
    return r.folder, doc, r.stderr


def test_ode_to_joy_plays_all_62_notes_with_the_defaults(demo):
    d, doc, err = demo
    assert doc["correct"] is True
    assert doc["played"] == doc["intended"] == ODE and len(ODE) == 62
    assert [a["name"] for a in doc["actuators"]] == ["G4", "A4", "D4", "B4", "C5", "D5"]
    for a in doc["actuators"]:
        for k in ("theta_deg", "ts_over_ro", "p_max_kpa_measured", "p_min_kpa_measured"):
            assert isinstance(a[k], float) and np.isfinite(a[k])
    for k in ("robust", "rules"):
        p, lo, hi = doc["yield"][k]
        assert 0 <= lo <= p <= hi <= 1
    assert doc["yield"]["robust"][0] >= doc["yield"]["rules"][0]
    # each step said what it did, in order
    assert [int(m) for m in re.findall(r"^step (\d)/6", err, re.M)] == [1, 2, 3, 4, 5, 6]


def test_the_report_shows_each_step_and_carries_its_figures_and_midi(demo):
    import base64
    import io

    import mido

    d, doc, _ = demo
    page = (d / doc["report"]).read_text()
    assert doc["report"].endswith("report.html")
    for heading in ("1. Threshold orderings", "2. Placement and geometry", "3–4. Manufactured",
                    "5. Performance", "6. Yield"):
        assert heading in page
    images = re.findall(r'<img alt="([^"]+)" src="data:image/png;base64,', page)
    assert images == ["chart", "Preisach plane", "measured PV curves", "performance timeline",
                      "yield"]
    assert 'class="bad"' not in page.split("5. Performance")[1].split("</p>")[1]
    assert page.count('<span class="ok"') == 62
    midi = re.search(r'href="data:audio/midi;base64,([^"]+)"', page).group(1)
    mid = mido.MidiFile(file=io.BytesIO(base64.b64decode(midi)))
    ons = [m.note for m in mid if m.type == "note_on" and m.velocity > 0]
    played = ons[-62:]
    names = {67: "G4", 69: "A4", 71: "B4", 72: "C5", 74: "D5", 62: "D4"}
    assert [names[n] for n in played] == ODE
    assert (d / doc["midi"]).read_bytes() == base64.b64decode(midi)


def test_the_reports_figures_read_at_the_pages_width(demo, monkeypatch, tmp_path):
    """Every figure of the report, drawn again from what the demo left: no text smaller than
    9 px at the page's width, no two texts drawn over each other, no axes over other axes
    (the chart's achievable range once covered a corner of a chart as an inset); and no
    issue numbers on the page."""
    import figcheck
    from snapbench.report import PAGE_PX, draw_figures

    d, doc, _ = demo
    monkeypatch.chdir(d)  # the document names its run files as the demo was given them
    drawn = draw_figures(doc, Chart.load(), tmp_path)
    assert sorted(drawn) == ["chart", "piano", "preisach", "pv", "yield"]
    for name, (_, fig) in drawn.items():
        assert figcheck.problems(fig, page_px=PAGE_PX) == [], name
    page = (d / doc["report"]).read_text()
    assert not re.search(r"(?<![\w&/])#\d+", page.split("<body>")[1].replace("&#", ""))


def test_the_report_opens_in_headless_chromium(demo):
    """The page as a reader's browser shows it: no console error, every figure decoded."""
    playwright = pytest.importorskip("playwright.sync_api")
    import shutil

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("headless Chromium: apt-get install chromium")
    d, doc, _ = demo
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=[
            "--no-sandbox", "--disable-gpu", "--disable-background-networking",
            "--disable-component-update", "--disable-sync", "--no-first-run"])
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            errors = []
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto((d / doc["report"]).resolve().as_uri())
            images = page.evaluate("[...document.images].map(i => [i.alt, i.complete, "
                                   "i.naturalWidth, i.getBoundingClientRect().width])")
        finally:
            browser.close()
    assert errors == []
    assert [alt for alt, *_ in images] == ["chart", "Preisach plane", "measured PV curves",
                                           "performance timeline", "yield"]
    for alt, complete, natural, shown in images:
        assert complete and natural > 0 and 0 < shown <= 1100, alt


def test_the_characterisation_measures_what_was_built(demo):
    """The PV runs recover each built actuator's thresholds to within MEAS_SIGMA_KPA, the
    Monte Carlo's measurement error; and the build carries the scatter (not the design)."""
    _, doc, _ = demo
    errs = [abs(a[f"{k}_kpa_measured"] - a[f"{k}_kpa_true"])
            for a in doc["actuators"] for k in ("p_max", "p_min")]
    assert max(errs) < cl.MEAS_SIGMA_KPA, errs
    moved = [abs(a["p_max_kpa_true"] - a["p_max_kpa_design"]) for a in doc["actuators"]]
    assert max(moved) > 0.1
    assert len({round(a["g_kpa_true"]) for a in doc["actuators"]}) > 3


def _seed(chart, acts, ode, want_ok: bool) -> int:
    """A seed whose build of ``acts`` plays (or does not), whatever the measurement error."""
    names = [a.name for a in acts]
    tol = cl.Tolerances()
    for seed in range(200):
        d = cl.Draws.sample(1, len(acts), seed)
        b = cl.build(chart, acts, 701.0, 10.0, tol, d)
        outs = set()
        for noise in (0.0, 1.0, -1.0):
            m = cl.build(chart, acts, 701.0, 10.0, tol,
                         cl.Draws(d.g, d.ts, d.end_a, d.end_b, d.align,
                                  np.full_like(d.g, noise), np.full_like(d.g, -noise)))
            outs.add(cl.verdict(ODE, names, b.p_max[0], b.p_min[0], m.p_max_measured[0],
                                m.p_min_measured[0], meas_sigma_kpa=tol.meas_sigma_kpa))
        if outs == {"ok"} if want_ok else "ok" not in outs:
            return seed
    raise AssertionError("no such seed")


@pytest.mark.parametrize("want_ok", [True, False])
def test_the_monte_carlos_verdict_is_the_rigs(tmp_path, chart, ode, placements, want_ok):
    """The yield's fast verdict (chart thresholds, measurement error, hysteron simulation)
    agrees with the whole chain on the simulated rig: a rules build it says plays, plays;
    one it says fails, stops before or in the performance."""
    from snapbench.loop import ClosedLoop

    seed = _seed(chart, placements["rules"], ode, want_ok)
    said = []
    # the demo's steps 1-5 (`demo --placement rules --seed S --yield 0 --pv-cycles 2`) in
    # this process, without the report nobody reads here
    loop = ClosedLoop(ODE, tmp_path / "D", placement="rules", seed=seed, builds=0,
                      pv_cycles=2, say=said.append)
    r = loop.new_round()
    assert [a.__dict__ for a in r.place()] == [a.__dict__ for a in placements["rules"]]
    r.manufacture()
    r.characterise()
    r.perform()
    doc = loop.doc
    assert doc["correct"] is want_ok, (seed, said)
    if not want_ok:
        assert doc.get("stopped", {}).get("step") == 5 or doc["played"] != ODE


def test_robust_placement_plays_more_often_than_the_rules_on_the_same_draws(
        chart, ode, placements):
    tol = cl.Tolerances()
    d = cl.Draws.sample(1000, 6, 11)
    y = {}
    for name, acts in placements.items():
        b = cl.build(chart, acts, 701.0, 10.0, tol, d)
        y[name] = cl.yield_of(ODE, acts, b, ode.s_max, ode.s_min, tol=tol)
    assert y["robust"].yield_[0] >= y["rules"].yield_[0]
    # and by more than chance: the intervals do not overlap
    assert y["robust"].yield_[1] > y["rules"].yield_[2], (y["robust"].yield_, y["rules"].yield_)
    # the rules' failures are named: where the S8 gap left no room
    assert y["rules"].pairs and sum(y["rules"].reasons.values()) == y["rules"].verdicts.count(
        "levels") + y["rules"].verdicts.count("order") + y["rules"].verdicts.count("played")


def test_the_robust_placement_keeps_the_orderings_the_stroke_and_the_supply(chart, ode,
                                                                            placements):
    acts = {a.name: a for a in placements["robust"]}
    pmax = [acts[x].p_max_kpa for x in ode.s_max]
    pmin = [acts[x].p_min_kpa for x in ode.s_min]
    assert np.all(np.diff(pmax) > cl.PLAY_GAP_KPA) and np.all(np.diff(pmin) > cl.PLAY_GAP_KPA)
    assert max(pmax) < 60 and min(pmin) > 0
    for a in acts.values():
        assert chart.value("dy", a.theta_deg, a.ts_over_ro) >= 0.35
    tol = cl.Tolerances()
    est = {k: cl.log_yield_estimate(chart, v, ode.s_max, ode.s_min, 701.0, 10.0, tol)
           for k, v in placements.items()}
    assert est["robust"] > est["rules"]


NAMES = ["A", "B", "C"]
TUNE = ["A", "B", "C", "B", "A"]


def _v(pmax, pmin, meas_max=None, meas_min=None, **kw):
    pmax, pmin = np.array(pmax, float), np.array(pmin, float)
    return cl.verdict(TUNE, NAMES, pmax, pmin,
                      pmax if meas_max is None else np.array(meas_max, float),
                      pmin if meas_min is None else np.array(meas_min, float),
                      meas_sigma_kpa=0.0, **kw)


def test_a_verdict_names_how_a_build_fails():
    sol = solver.solve(TUNE, max_solutions=1).solutions[0]
    order = {x: i for i, x in enumerate(sol.s_max)}
    rank = {x: i for i, x in enumerate(sol.s_min)}
    pmax = [10.0 + 5 * order[x] for x in NAMES]
    pmin = [2.0 + 2 * rank[x] for x in NAMES]
    assert _v(pmax, pmin) == "ok"
    # two p_max 0.3 kPa apart: no level fits between them
    close = list(pmax)
    lo, hi = sol.s_max[0], sol.s_max[1]
    close[NAMES.index(hi)] = close[NAMES.index(lo)] + 0.3
    assert _v(close, pmin) == "levels"
    # the lowest p_min below the level's margin: it would need a vacuum
    low = list(pmin)
    low[NAMES.index(sol.s_min[0])] = 0.1
    assert _v(pmax, low) == "levels"
    # measured wrong: X's level (half way to the next p_max, 17.5 kPa) stays below its real
    # p_max of 18 kPa, still below the next one (20 kPa)
    x = sol.s_max[1]
    real = list(pmax)
    real[NAMES.index(x)] += 3.0
    assert _v(real, pmin, meas_max=pmax) == "played"
    assert _v([np.nan, 1, 2], pmin) == "chart"


def test_an_ordering_that_cannot_play_is_an_order_failure():
    # every ordering of p_max and of p_min: "ok" if the solver plays it, else "order"
    sol = solver.solve(TUNE, max_solutions=50).solutions
    playable = {(tuple(s.s_max), tuple(s.s_min)) for s in sol}
    good = [10.0 + 5 * sol[0].s_max.index(n) for n in NAMES]
    good_min = [2.0 + 2 * sol[0].s_min.index(n) for n in NAMES]
    kinds = set()
    for pa, pb in itertools.product(itertools.permutations(range(3)), repeat=2):
        pmax = [10.0 + 5 * pa[i] for i in range(3)]
        pmin = [2.0 + 2 * pb[i] for i in range(3)]
        s_max = tuple(sorted(NAMES, key=lambda n: pmax[NAMES.index(n)]))
        s_min = tuple(sorted(NAMES, key=lambda n: pmin[NAMES.index(n)]))
        want = "ok" if (s_max, s_min) in playable else "order"
        assert _v(pmax, pmin) == want, (s_max, s_min)
        kinds.add(want)
        if want == "order":
            # the signal follows the measured thresholds, not the true ones: true ones in an
            # order that plays, measured in this one, is still an order failure
            assert _v(good, good_min, meas_max=pmax, meas_min=pmin) == "order", (s_max, s_min)
    assert kinds == {"ok", "order"}


def test_an_executor_gives_the_same_verdicts_as_this_process(chart, ode, placements):
    tol = cl.Tolerances()
    acts = placements["rules"]
    b = cl.build(chart, acts, 701.0, 10.0, tol, cl.Draws.sample(120, 6, 5))
    here = cl.yield_of(ODE, acts, b, ode.s_max, ode.s_min, tol=tol)
    with ThreadPoolExecutor(2) as ex:  # anything with submit, as a dask client
        there = cl.yield_of(ODE, acts, b, ode.s_max, ode.s_min, tol=tol, executor=ex, chunk=7)
    assert there.verdicts == here.verdicts and there.yield_ == here.yield_
    from snapbench.design.shell.study import shell_pool

    with shell_pool(2) as pool:  # the study's spawned pool: the chunks pickle and import
        spawned = cl.yield_of(ODE, acts, b, ode.s_max, ode.s_min, tol=tol, executor=pool)
    assert spawned.verdicts == here.verdicts


def test_a_dask_scheduler_gives_the_same_verdicts(chart, ode, placements):
    """`--scheduler ADDRESS`: the verdicts computed on a dask.distributed cluster (here a
    LocalCluster in this process, reached by its address as a remote one would be)."""
    distributed = pytest.importorskip("distributed")
    tol = cl.Tolerances()
    acts = placements["rules"]
    b = cl.build(chart, acts, 701.0, 10.0, tol, cl.Draws.sample(100, 6, 8))
    here = cl.yield_of(ODE, acts, b, ode.s_max, ode.s_min, tol=tol)
    with distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None) as c:
        with cl.executor(100, 2, c.scheduler_address) as ex:
            assert isinstance(ex, distributed.Client)
            there = cl.yield_of(ODE, acts, b, ode.s_max, ode.s_min, tol=tol, executor=ex,
                                chunk=9)
    assert there.verdicts == here.verdicts


def test_wilson_interval():
    # reference values: k = 0 (upper = z^2 / (n + z^2)) and a textbook case, 81 of 263
    p, lo, hi = cl.wilson(0, 1000)
    assert (p, lo) == (0.0, 0.0) and hi == pytest.approx(3.8415 / 1003.8415, rel=1e-4)
    p, lo, hi = cl.wilson(81, 263)
    assert lo == pytest.approx(0.2553, abs=1e-4) and hi == pytest.approx(0.3662, abs=1e-4)


def test_a_build_draws_its_own_scatter(chart, placements):
    acts = placements["robust"]
    a = cl.build(chart, acts, 701.0, 10.0, cl.Tolerances(), cl.Draws.sample(2000, 6, 3))
    rel = a.g_kpa / 701.0 - 1
    assert abs(rel.std() - 0.05) < 0.003 and abs(rel.mean()) < 0.003
    none = cl.build(chart, acts, 701.0, 10.0, cl.Tolerances.none(), cl.Draws.sample(1, 6, 3))
    assert np.allclose(none.p_max[0], [x.p_max_kpa for x in acts], rtol=0, atol=0.05)
    th = a.theta_deg - np.array([x.theta_deg for x in acts])
    reach = cl.Tolerances().reach(10.0)
    assert 0.5 * reach[0] < np.abs(th).max() <= reach[0]


def test_midi_melodies(tmp_path):
    """A feasible MIDI melody plays; an infeasible one stops after step 1 with the witness;
    one whose thresholds do not fit the supply stops after step 2; neither writes a run."""
    write_midi(tmp_path / "ok.mid", "G4 A4 G4 B4 G4 A4 G4".split())
    write_midi(tmp_path / "bad.mid", "C4 D4 E4 D4 C4 E4 C4".split())
    write_midi(tmp_path / "wide.mid", "C4 D4 E4 F4 G4 A4 B4 C5 D5 E5 F5 G5 F5 E5 D5 C5 B4 A4 "
                                      "G4 F4 E4 D4 C4".split())
    p = run("demo", "--midi", "ok.mid", "--out", "OK", "--json", "--yield", "50",
            "--pv-cycles", "1", cwd=tmp_path)
    doc = json.loads(p.stdout)
    assert p.returncode == 0 and doc["correct"] and doc["played"] == "G4 A4 G4 B4 G4 A4 G4".split()
    p = run("demo", "--midi", "bad.mid", "--out", "BAD", "--json", cwd=tmp_path)
    doc = json.loads(p.stdout)
    assert p.returncode == 1 and doc["stopped"]["step"] == 1
    assert "Shortest unplayable passage: notes 1-7 of 7" in doc["witness"]
    assert "step 1/6 (orderings): no threshold ordering" in p.stderr
    p = run("demo", "--midi", "wide.mid", "--out", "WIDE", "--json", cwd=tmp_path)
    doc = json.loads(p.stdout)
    assert p.returncode == 1 and doc["stopped"]["step"] == 2, p.stderr
    assert "nothing was built and nothing moved" in p.stderr
    for folder in ("BAD", "WIDE"):  # the page and its document, no run
        assert sorted(x.name for x in (tmp_path / folder).iterdir()) == ["demo.json",
                                                                         "report.html"]
        assert json.loads((tmp_path / folder / "demo.json").read_text())["stopped"]["step"] \
            == (1 if folder == "BAD" else 2)
    # the report of the unplayable melody shows the witness in full, and no step it never
    # reached
    page = (tmp_path / "BAD" / "report.html").read_text()
    assert "Shortest unplayable passage: notes 1-7 of 7" in page and "<pre>" in page
    assert "Stopped here" in page
    for heading in ("2. Placement", "3–4. Manufactured", "5. Performance", "6. Yield"):
        assert heading not in page
    page = (tmp_path / "WIDE" / "report.html").read_text()
    assert "2. Placement" in page and "Stopped here" in page and "5. Performance" not in page


@pytest.mark.parametrize("args, needle", [
    (["--g-scatter", "40%"], "--g-scatter"),
    (["--g-scatter", "lots"], "--g-scatter"),
    (["--machining", "-5um"], "--machining"),
    (["--alignment", "2mm"], "--alignment"),
    (["--scheduler", "localhost"], "--scheduler"),
    (["--midi", "notmidi.mid"], "notmidi.mid"),
    (["--midi", "cut.mid"], "cut.mid: it ends early"),
    (["--notes", ""], "no notes given"),  # not taken for its absence (Ode to Joy)
    (["--melody", "ode-to-joy", "--notes", "A B"], "give the melody once"),
    (["--out", "afile"], "is a file"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, needle):
    (tmp_path / "notmidi.mid").write_text("not a MIDI file")
    write_midi(tmp_path / "cut.mid", "G4 A4 G4".split())
    whole = (tmp_path / "cut.mid").read_bytes()
    (tmp_path / "cut.mid").write_bytes(whole[: len(whole) // 2])
    (tmp_path / "afile").write_text("")
    argv = list(args) if "--out" in args else [*args, "--out", "D"]
    p = run("demo", *argv, cwd=tmp_path, timeout=120)
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and needle in p.stderr
    assert not (tmp_path / "D" / "report.html").exists()


@pytest.mark.parametrize("name", ["report.html", "piano.G4.pv.h5"])
def test_an_earlier_demo_is_not_overwritten(tmp_path, name):
    (tmp_path / "D").mkdir()
    (tmp_path / "D" / name).write_text("earlier")
    p = run("demo", "--out", "D", cwd=tmp_path, timeout=120)
    assert p.returncode == 2 and "--overwrite" in p.stderr
    assert (tmp_path / "D" / name).read_text() == "earlier"


def test_the_demos_yield_builds_both_placements_on_the_same_draws(tmp_path, chart, ode,
                                                                  placements, monkeypatch):
    """The issue's "side by side on the same samples": one set of draws, from seed + 1, for
    both placements (the loop's step 6, as the demo runs it)."""
    from snapbench.loop import ClosedLoop

    seen = []
    real = cl.build

    def spy(chart, acts, g_kpa, ro_mm, tol, d):
        seen.append((acts[0].name, d.g.copy(), d.ts.copy(), d.align.copy()))
        return real(chart, acts, g_kpa, ro_mm, tol, d)

    monkeypatch.setattr(cl, "build", spy)
    loop = ClosedLoop(ODE, tmp_path / "d", seed=4, builds=50, workers=1)
    assert loop.orderings().s_max == ode.s_max
    r = loop.new_round()
    r.designs = placements
    r.yield_()
    assert len(seen) == 2
    want = cl.Draws.sample(50, 6, 5)
    for _, g, ts, align in seen:
        assert np.array_equal(g, want.g) and np.array_equal(ts, want.ts)
        assert np.array_equal(align, want.align)
    assert set(r.doc["yield"]) == {"rules", "robust"}


def test_a_killed_characterisation_resumes_with_the_built_actuator(tmp_path, demo):
    """SIGKILL the demo in its first PV run (preconditioning), then that run's resume (in the
    measurement), and finish it with `run pv --resume`: one continuous record of the same
    built actuator (its run file holds the curve's keys), every cycle once, and thresholds as
    the uninterrupted demo measured them."""
    import os
    import random

    from crash import run_until
    from snapbench.records import runfile

    seed = int(os.environ.get("SNAPBENCH_KILL_SEED") or int.from_bytes(os.urandom(4), "little"))
    rng = random.Random(seed)
    # G4's PV run (the default demo's first): 6,542 rows, measurement from row ~4,670; a kill
    # aims 1,000 rows or more before the end: on a loaded machine a poll every 20 ms has let
    # 700 pass (seed 3991620689 aimed at 5,844 and the run finished first)
    moments = [("rows", rng.randrange(200, 4300)), ("rows", rng.randrange(4900, 5500))]
    out = tmp_path / "D" / "piano.G4.pv.h5"
    seen = []
    for args, moment in zip((["demo", "--out", str(tmp_path / "D"), "--yield", "0"],
                             ["run", "pv", "--resume", str(out), "--yes"]), moments):
        assert run_until(args, out, moment) == "killed", (seed, moment)
        seen.append(runfile.read(out).samples["t_s"].copy())
    p = run("run", "pv", "--resume", str(out), "--yes", "--json")
    assert p.returncode == 0, (seed, p.stderr[-500:])
    r = runfile.read(out)
    m = r.measurement()
    assert r.status == "resumed" and sum(e["kind"] == "attempt" for e in r.events) == 3, seed
    strokes = list(zip(m["cycle"].tolist(), m["stroke"].tolist()))
    assert sorted(set(m["cycle"].tolist())) == [0, 1, 2], seed
    assert len({strokes.count(s) for s in set(strokes)}) == 1 and len(set(strokes)) == 6, seed
    t = r.samples["t_s"]
    assert np.all(np.diff(t) > 0), seed
    assert all(np.array_equal(t[:s.size], s) for s in seen), seed  # no earlier row lost
    ref = next(a for a in demo[1]["actuators"] if a["name"] == "G4")
    for k in ("p_max", "p_min"):
        got = r.analysis[f"{k}_kpa"]
        sigma = r.analysis[f"{k}_std_kpa"]
        assert abs(got - ref[f"{k}_kpa_measured"]) <= max(3 * sigma, 0.01), (seed, k, got, ref)
    # the whole curve, not only its thresholds: the same actuator, not one of its p_max and p_min
    g4 = next(a["pv_run"] for a in demo[1]["actuators"] if a["name"] == "G4")
    whole = runfile.read(demo[0] / g4).analysis["curve"]
    for name, cur in r.analysis["curve"].items():
        assert np.array_equal(cur["volume_ul"], whole[name]["volume_ul"]), (seed, name)
        dp = np.nanmax(np.abs(np.subtract(cur["p_kpa"], whole[name]["p_kpa"])))
        assert dp < 0.05, (seed, name, dp)
