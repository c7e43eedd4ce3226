"""The yield Monte Carlo of `snapbench demo` (#10): its speed in this process against the
parameter study's pool, its verdict against the whole chain on the simulated rig, and the two
placements' yields on the same draws.

1. 1,000 and 20,000 builds of Ode to Joy's rules and robust placements (PDMS, r_o 10 mm, the
   default tolerances): wall time in this process and on ``shell_pool(2)`` (spawned, pool start
   included), in one run. The demo stays in process below ``IN_PROCESS_BELOW`` builds.
2. ``--chain N`` builds of each placement (seeds 0..N-1, none chosen) through the whole chain
   (`snapbench demo --seed S --yield 0`: six PV characterisations and the performance on the
   simulated rig): does the chain play exactly when the Monte Carlo's verdict says so? And the
   wall time of one build each way.
3. The yields with their 95 % intervals, and the interval's half-width against the builds.

    ./dev bench bench_yield [--chain 8]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

from snapbench.design import closedloop as cl
from snapbench.design.chart import Chart
from snapbench.design.sequence import solver
from snapbench.design.sequence.melodies import builtin
from snapbench.design.shell.study import shell_pool

G, RO = 701.0, 10.0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--chain", type=int, default=8, help="whole-chain builds per placement")
    args = ap.parse_args()
    notes = builtin("ode-to-joy")
    sol = solver.solve(notes, max_solutions=1).solutions[0]
    chart = Chart.load()
    tol = cl.Tolerances()
    t = time.perf_counter()
    rules, relax, floor = cl.rules_placement(chart, sol.s_max, sol.s_min, G, inset=tol.reach(RO))
    t_rules = time.perf_counter() - t
    t = time.perf_counter()
    robust = cl.robust_placement(chart, sol.s_max, sol.s_min, G, RO, tol, start=rules)
    t_robust = time.perf_counter() - t
    designs = {"rules": rules, "robust": robust}
    print(f"placements: rules {t_rules:.2f} s (sensitivity limits x{relax:g}, lowest p_min "
          f">= {floor:g} kPa), robust ascent "
          f"{t_robust:.2f} s")
    for name, acts in designs.items():
        print(f"  {name:6} " + "  ".join(f"{a.name} {a.p_max_kpa:.1f}/{a.p_min_kpa:.2f}"
                                          for a in acts))

    print("\n1. speed: builds of both placements, this process vs shell_pool(2)")
    print(f"{'builds':>7} {'in process s':>13} {'pool(2) s':>10} {'pool/in':>8}")
    results = {}
    for n in (1000, 20000):
        d = cl.Draws.sample(n, 6, 1)
        times = {}
        for where in ("here", "pool"):
            t = time.perf_counter()
            if where == "pool":
                with shell_pool(2) as ex:
                    out = {k: cl.yield_of(notes, a, cl.build(chart, a, G, RO, tol, d), sol.s_max,
                                          sol.s_min, tol=tol, executor=ex)
                           for k, a in designs.items()}
            else:
                out = {k: cl.yield_of(notes, a, cl.build(chart, a, G, RO, tol, d), sol.s_max,
                                      sol.s_min, tol=tol) for k, a in designs.items()}
            times[where] = time.perf_counter() - t
            if where == "here":
                results[n] = out
            else:
                assert all(out[k].verdicts == results[n][k].verdicts for k in out)
        print(f"{n:7d} {times['here']:13.2f} {times['pool']:10.2f} "
              f"{times['pool'] / times['here']:8.2f}")

    print("\n3. yields on the same draws (seed 1), 95 % Wilson intervals")
    for n, out in results.items():
        for k, y in out.items():
            p, lo, hi = y.yield_
            print(f"  {n:6d} builds {k:6}: {100 * p:5.1f} % [{100 * lo:5.1f}, {100 * hi:5.1f}]  "
                  f"half-width {50 * (hi - lo):.2f} pp; failed: {y.reasons}; pairs: "
                  f"{dict(list(y.pairs.items())[:4])}")

    if args.chain:
        print(f"\n2. the Monte Carlo's verdict vs the whole chain, seeds 0..{args.chain - 1}")
        agree, total, t_chain, t_mcs = 0, 0, [], []
        for name, acts in designs.items():
            for seed in range(args.chain):
                d = cl.Draws.sample(1, 6, seed)
                b = cl.build(chart, acts, G, RO, tol, d)
                t = time.perf_counter()
                v = cl.verdicts(notes, [a.name for a in acts], b,
                                meas_sigma_kpa=tol.meas_sigma_kpa)[0]
                t_mc = time.perf_counter() - t
                t_mcs.append(t_mc)
                with tempfile.TemporaryDirectory() as tmp:
                    t = time.perf_counter()
                    p = subprocess.run([sys.executable, "-m", "snapbench.cli", "demo",
                                        "--placement", name, "--seed", str(seed), "--yield",
                                        "0", "--out", os.path.join(tmp, "D"), "--json"],
                                       capture_output=True, text=True)
                    t_chain.append(time.perf_counter() - t)
                doc = json.loads(p.stdout)
                same = (v == "ok") == bool(doc["correct"])
                agree += same
                total += 1
                how = ("plays" if doc["correct"] else
                       f"stopped at step {doc['stopped']['step']}" if doc.get("stopped") else
                       "played wrong")
                print(f"  {name:6} seed {seed}: Monte Carlo {v:7} chain {how:18} "
                      f"{'agree' if same else 'DISAGREE'}  ({t_mc * 1e3:.1f} ms vs "
                      f"{t_chain[-1]:.0f} s)")
        print(f"  agreement {agree} of {total}; one build (medians): whole chain "
              f"{statistics.median(t_chain):.0f} s vs Monte Carlo "
              f"{1e3 * statistics.median(t_mcs):.1f} ms")


if __name__ == "__main__":
    main()
