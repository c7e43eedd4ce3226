"""Shell model: run time against error (the analogue of Fig. S11B) and the cost of one cycle.

Mesh study at (46 deg, t_s/r_o 0.144): p_max/G to p_max (inflation only) at 2, 4, 6 and 8
elements across the shell, each at two step sizes; the change from the next coarser mesh is the
error estimate. Then one whole cycle (both strokes, both snaps) at the default mesh.

    ./dev bench bench_shell
"""

from __future__ import annotations

import time
import warnings

from snapbench.design.geometry import Geometry
from snapbench.design.shell import ShellModel, simulate, thresholds

warnings.filterwarnings("ignore", module="felupe")


def main() -> None:
    g = Geometry(46, 1.44)
    print("| elements across t_s | dofs | p_max/G (step 0.05) | change | seconds | "
          "p_max/G (step 0.025) | seconds |")
    print("|---|---|---|---|---|---|---|")
    prev = None
    for nt in (2, 4, 6, 8):
        row = []
        for ds in (0.05, 0.025):
            t0 = time.perf_counter()
            m = ShellModel(g, n_thick=nt)
            pm = thresholds(simulate(m, ds_volume=ds, until="pmax"))["p_max_over_g"]
            row += [pm, time.perf_counter() - t0]
            if nt == 8:
                break
        change = "—" if prev is None else f"{(row[0] - prev) / prev * 100:+.2f} %"
        fine = f"{row[2]:.5f} | {row[3]:.1f}" if len(row) > 2 else "— | —"
        print(f"| {nt} | {m.n} | {row[0]:.5f} | {change} | {row[1]:.1f} | {fine} |")
        prev = row[0]
    for nt in (4, 6):
        t0 = time.perf_counter()
        c = simulate(ShellModel(g, n_thick=nt))
        r = thresholds(c)
        pmin = "none" if r["p_min_over_g"] is None else f"{r['p_min_over_g']:.4f}"
        print(f"\nwhole cycle, {nt} across: {time.perf_counter() - t0:.1f} s, {c.steps} steps, "
              f"{c.newton} iterations; p_max/G {r['p_max_over_g']:.4f}, p_min/G {pmin}, "
              f"closure error {c.closure_error:.1e}")


if __name__ == "__main__":
    main()
