"""The calibrated chart against the worlds where the model is wrong (#27), through the whole
chain on the simulated rig: `demo` builds and measures, `runs index` and `design calibrate`
fit, `run pv --world` measures what `--suggest` proposes.

1. Held-out error. 20 geometries drawn uniformly (seed 0) from the region where Ode to Joy's
   designs lie (the placements of both rounds of `demo --world W`, each +/- 5 deg and
   +/- 0.02 in t_s/r_o) and 20 from the whole chart, in `paper` and `paper-sharp`. The baseline is the model's
   chart; then the chart calibrated on the 6 actuators of one demo round (seed 0), then on
   those plus the 6 that `design calibrate --suggest 6 --melody ode-to-joy` proposes (where
   the redesign lies), and (reported beside them) plus the 6 it proposes without a melody
   (over the whole chart), or 6 random geometries of the chart the rig can measure. Reported: p_min/G's
   error, how many are within 0.003 G, and how many the 90 % intervals cover.
2. What to mould next, over --seeds seeds (demo seeds 0..N-1, none chosen), in `paper`: the
   yield of the redesign (1,000 builds from the world's truth, robust placement on the
   chart calibrated on the demo's 6 plus 6 more) when the 6 are the melody's suggestions
   against 6 random geometries of the chart (seeded); and the held-out error over the
   whole chart when they are the suggestions without a melody against the same random ones.

Every measurement is a simulated PV run (3 cycles) through the CLI, as a bench would make it;
the calibration reads only the catalog (never the `simulated` attribute).

    ./dev bench bench_calibration [--seeds 10] [--workers 2]
    ./dev bench bench_calibration --report     # the tables again, from the saved results
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

CLI = [sys.executable, "-m", "snapbench.cli"]
G, RO, K, BUILDS = 701.0, 10.0, 6, 1000
WITHIN, Z90 = 0.003, 1.6449


def cli(*args, cwd=None, refused_ok=False) -> dict | None:
    p = subprocess.run(CLI + [str(a) for a in args], capture_output=True, text=True, cwd=cwd,
                       timeout=1800)
    if p.returncode == 2 and refused_ok:
        return {"refused": p.stderr.strip()}
    if p.returncode not in (0, 1):
        raise RuntimeError(f"{' '.join(map(str, args))}: {p.stderr[-800:]}")
    out = p.stdout.strip().splitlines()
    try:
        return json.loads(out[-1]) if out else None
    except json.JSONDecodeError:
        return None


def design_region(chart, acts, n: int, seed: int) -> np.ndarray:
    """n geometries uniform over the union of the boxes +/- 5 deg, +/- 0.02 around ``acts``
    (rejection: a point of the boxes' hull is kept where it is in a box and on the chart)."""
    rng = np.random.default_rng(seed)
    th = np.array([a["theta_deg"] for a in acts])
    ts = np.array([a["ts_over_ro"] for a in acts])
    out = []
    while len(out) < n:
        a = rng.uniform(th.min() - 5, th.max() + 5)
        b = rng.uniform(ts.min() - 0.02, ts.max() + 0.02)
        if (np.any((abs(th - a) <= 5) & (abs(ts - b) <= 0.02))
                and np.isfinite(chart.value("p_min", a, b))):
            out.append((a, b))
    return np.array(out)


def whole_chart(chart, n: int, seed: int, measurable: bool = False) -> np.ndarray:
    """n geometries uniform over the chart's region; ``measurable``: only those the rig can
    characterise by the model's chart (as `--suggest` keeps to by the calibrated one)."""
    from snapbench.protocols.pv import PVParams

    pv = PVParams()
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        a = rng.uniform(chart.theta_axis[0], chart.theta_axis[-1])
        b = rng.uniform(chart.ts_axis[0], chart.ts_axis[-1])
        if not np.isfinite(chart.value("p_min", a, b)):
            continue
        if measurable and not (G * chart.value("p_max", a, b) <= 0.85 * 60.0 and
                               chart.value("dv", a, b) * RO ** 3
                               <= pv.draw_ul / pv.precondition_factor / 1.05):
            continue
        out.append((a, b))
    return np.array(out)


def measure(world: str, geoms, batch: str, folder: Path, catalog: Path) -> int:
    """A simulated PV run of an actuator built exactly at each geometry (run pv --world);
    returns how many the rig refused (its truth beyond the ceiling or the stroke)."""
    refused = 0
    for i, (th, ts) in enumerate(geoms):
        out = folder / f"{batch}-{i}.h5"
        r = cli("run", "pv", "--out", out, "--yes", "--world", world, "--catalog", catalog,
                "--actuator", f"id={batch}-{i} theta={th:.4f} ts={ts * RO:.5f}mm ro={RO:g}mm "
                              f"material=pdms batch={batch}", refused_ok=True)
        refused += bool(r and "refused" in r)
    return refused


def calibrate(catalog: Path, out: Path, *extra) -> dict:
    return cli("design", "calibrate", "--catalog", catalog, "--out", out, "--json", *extra)


def errors(cal_path, chart, world_name: str, sets: dict) -> dict:
    """Per held-out set: p_min/G's error, and the 90 % intervals' coverage."""
    from snapbench.design.calibration import Calibration
    from snapbench.mocks.worlds import world

    c = Calibration.load(cal_path).chart(chart, "pdms") if cal_path else chart
    out = {}
    for name, pts in sets.items():
        truth = world(world_name).thresholds(chart, pts[:, 0], pts[:, 1])[1]
        est = np.asarray(c.value("p_min", pts[:, 0], pts[:, 1]), float)
        sd = np.asarray(c.sd("p_min", pts[:, 0], pts[:, 1]), float)
        err = np.abs(est - truth)
        out[name] = {"max": float(err.max()), "mean": float(err.mean()),
                     "rms": float(np.sqrt(np.mean(err ** 2))),
                     "within": int(np.sum(err <= WITHIN)),
                     "covered": int(np.sum(err <= Z90 * sd)), "n": int(err.size)}
    return out


def yield_after(cal_path, chart, world_name: str, seed: int) -> float:
    """The redesign's yield on the calibrated chart: 1,000 builds of the world's truth."""
    from snapbench.design import closedloop as cl
    from snapbench.design.calibration import Calibration
    from snapbench.design.sequence import solver
    from snapbench.design.sequence.melodies import builtin
    from snapbench.mocks.worlds import world

    notes = builtin("ode-to-joy")
    sol = solver.solve(notes, max_solutions=1).solutions[0]
    cc = Calibration.load(cal_path).chart(chart, "pdms")
    tol = cl.Tolerances()
    acts = cl.robust_placement(cc, sol.s_max, sol.s_min, G, RO, tol)
    b = cl.build(world(world_name).truth(chart), acts, G, RO, tol,
                 cl.Draws.sample(BUILDS, len(acts), seed + 1))
    return cl.yield_of(notes, acts, b, sol.s_max, sol.s_min, tol=tol).yield_[0]


def one_seed(args) -> dict:
    """Seed ``seed`` in ``world_name``: the demo's round, then each arm's 6 measured and the
    chart calibrated on the 12."""
    world_name, seed, rand_geoms, sets = args
    from snapbench.design.chart import Chart

    chart = Chart.load()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        demo = cli("demo", "--world", world_name, "--rounds", "1", "--seed", seed, "--yield", 0,
                   "--out", tmp / "demo", "--json")
        res = {"seed": seed, "world": world_name, "round1_correct": demo["correct"],
               "model": errors(None, chart, world_name, sets)}
        base = tmp / "base.sqlite"
        cli("runs", "index", tmp / "demo", "--catalog", base)
        cal0 = tmp / "cal0.json"
        calibrate(base, cal0)
        res["after_demo"] = {"held_out": errors(cal0, chart, world_name, sets),
                             "yield": yield_after(cal0, chart, world_name, seed)}
        arms = {"melody": calibrate(base, tmp / "s1.json", "--suggest", K, "--melody",
                                    "ode-to-joy")["suggest"]["suggestions"],
                "sd": calibrate(base, tmp / "s2.json", "--suggest", K)["suggest"]["suggestions"],
                "random": [{"theta_deg": a, "ts_over_ro": b} for a, b in rand_geoms]}
        for arm, sugg in arms.items():
            cat = tmp / f"{arm}.sqlite"
            cli("runs", "index", tmp / "demo", "--catalog", cat)
            geoms = [(float(s["theta_deg"]), float(s["ts_over_ro"])) for s in sugg]
            (tmp / arm).mkdir()
            refused = measure(world_name, geoms, f"{arm}{seed}", tmp / arm, cat)
            cal = tmp / f"cal-{arm}.json"
            doc = calibrate(cat, cal)
            res[arm] = {"geometries": geoms, "measurements": doc["measurements"],
                        "refused": refused,
                        "held_out": errors(cal, chart, world_name, sets),
                        "yield": yield_after(cal, chart, world_name, seed)}
    res["seconds"] = time.perf_counter() - t0
    return res


def _cell(e: dict) -> str:
    return f"{e['within']:2d}/{e['n']} in, {e['covered']:2d} cov, max {e['max']:.4f}"


def report(results: list) -> None:
    """The benchmark's tables, from its results (one per world and seed)."""
    print("1. held-out p_min/G (20 geometries each set; 'in': within 0.003 G, 'cov': inside "
          "the 90 % interval; the model's chart has no interval)")
    cols = ("model", "after_demo", "melody", "sd", "random")
    print(f"{'world':12} {'set':7} " + " ".join(f"{c:>30}" for c in cols))
    for r in results[:2]:
        for name in ("region", "whole"):
            cells = [_cell(r["model"][name])] + [_cell(r[c]["held_out"][name])
                                                 for c in cols[1:]]
            print(f"{r['world']:12} {name:7} " + " ".join(f"{c:>30}" for c in cells))
    paper = [r for r in results if r["world"] == "paper"]
    print(f"\n2. what to mould next, paper world, {len(paper)} seeds: yield of the redesign "
          f"({BUILDS} builds of the truth) and whole-chart held-out RMS of p_min/G")
    print(f"{'seed':>4} {'round1':>7} {'yield demo':>10} {'melody':>8} {'random':>8} "
          f"{'rms demo':>9} {'sd':>8} {'random':>8} {'s':>5}")
    for r in paper:
        print(f"{r['seed']:4d} {'played' if r['round1_correct'] else 'no':>7} "
              f"{100 * r['after_demo']['yield']:9.1f}% {100 * r['melody']['yield']:7.1f}% "
              f"{100 * r['random']['yield']:7.1f}% "
              f"{r['after_demo']['held_out']['whole']['rms']:9.4f} "
              f"{r['sd']['held_out']['whole']['rms']:8.4f} "
              f"{r['random']['held_out']['whole']['rms']:8.4f} {r['seconds']:5.0f}")
    ym = [r["melody"]["yield"] for r in paper]
    yr = [r["random"]["yield"] for r in paper]
    es = [r["sd"]["held_out"]["whole"]["rms"] for r in paper]
    er = [r["random"]["held_out"]["whole"]["rms"] for r in paper]
    print(f"melody suggestions beat random on the yield in {sum(a > b for a, b in zip(ym, yr))}"
          f" of {len(paper)} seeds; mean {100 * np.mean(ym):.1f} % against "
          f"{100 * np.mean(yr):.1f} %")
    print(f"suggestions without a melody beat random on the held-out RMS in "
          f"{sum(a < b for a, b in zip(es, er))} of {len(paper)}; mean {np.mean(es):.4f} "
          f"against {np.mean(er):.4f}")
    reg = {arm: [r[arm]["held_out"]["region"]["within"] for r in paper]
           for arm in ("melody", "random")}
    for arm, v in reg.items():
        print(f"design region within 0.003 G over the {len(v)} seeds, {arm}: "
              f"{', '.join(map(str, v))} (at least 18 in {sum(x >= 18 for x in v)})")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--report", action="store_true",
                    help="print the tables again from benchmarks/output/bench_calibration.json")
    args = ap.parse_args()
    out = Path(__file__).parent / "output"
    if args.report:
        report(json.loads((out / "bench_calibration.json").read_text()))
        return
    from snapbench.design.chart import Chart

    chart = Chart.load()
    t0 = time.perf_counter()
    # where Ode to Joy's designs lie: the placements of both rounds of `demo --world W`
    # (seed 0; the first round's is the model chart's, the same for every seed)
    sets, first = {}, {}
    for w in ("paper", "paper-sharp"):
        with tempfile.TemporaryDirectory() as tmp:
            d = cli("demo", "--yield", 0, "--out", Path(tmp) / "d", "--json", "--world", w)
        placements = [a for r in d["rounds"] for a in r["design"]]
        first[w] = d["rounds"][0]["correct"]
        sets[w] = {"region": design_region(chart, placements, 20, 0),
                   "whole": whole_chart(chart, 20, 0)}
    rng = np.random.default_rng(12345)
    rand = [whole_chart(chart, K, int(rng.integers(2**31)), measurable=True)
            for _ in range(args.seeds)]
    jobs = [(w, 0, rand[0], sets[w]) for w in ("paper", "paper-sharp")]
    jobs += [("paper", s, rand[s], sets["paper"]) for s in range(1, args.seeds)]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(one_seed, jobs))

    report(results)
    out.mkdir(exist_ok=True)
    (out / "bench_calibration.json").write_text(json.dumps(results, indent=1, default=float))
    print(f"total {time.perf_counter() - t0:.0f} s (results: benchmarks/output/"
          "bench_calibration.json)")


if __name__ == "__main__":
    main()
