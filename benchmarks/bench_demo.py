"""`snapbench demo` (#10) against `snapbench run piano`, in one run.

Both characterise six simulated actuators with the PV protocol (3 cycles each) and play Ode to
Joy on the simulated rig; the demo also designs them from the chart (both placements), builds
them with scatter, runs the 1,000-build yield Monte Carlo of both placements and writes the
report. Each command runs ``--repeat`` times, alternating; reported: the median wall time of
each and their ratio (the issue's limit: the demo under 2 minutes).

    ./dev bench bench_demo [--repeat 3]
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

CLI = [sys.executable, "-m", "snapbench.cli"]


def timed(args, cwd) -> tuple[float, dict]:
    t = time.perf_counter()
    p = subprocess.run(CLI + args, capture_output=True, text=True, cwd=cwd)
    wall = time.perf_counter() - t
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(args)}: exit {p.returncode}: {p.stderr[-500:]}")
    return wall, json.loads(p.stdout.splitlines()[0])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    n = ap.parse_args().repeat
    walls = {"demo": [], "run piano": []}
    for i in range(n):
        with tempfile.TemporaryDirectory() as tmp:
            w, doc = timed(["demo", "--out", os.path.join(tmp, "D"), "--json"], tmp)
            walls["demo"].append(w)
            assert doc["correct"], "the demo did not play"
            w, res = timed(["run", "piano", "--rig", "sim", "--melody", "ode-to-joy", "--out",
                            os.path.join(tmp, "P.h5"), "--yes", "--json"], tmp)
            walls["run piano"].append(w)
            assert res["correct"]
        print(f"round {i + 1}: demo {walls['demo'][-1]:.1f} s, run piano "
              f"{walls['run piano'][-1]:.1f} s ({walls['demo'][-1] / walls['run piano'][-1]:.2f}x)")
    med = {k: statistics.median(v) for k, v in walls.items()}
    print(f"median of {n}: demo {med['demo']:.1f} s, run piano {med['run piano']:.1f} s: the "
          f"demo takes {med['demo'] / med['run piano']:.2f}x run piano's time "
          f"({'under' if med['demo'] < 120 else 'OVER'} the 2 min limit)")


if __name__ == "__main__":
    main()
