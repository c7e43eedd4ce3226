"""Round trip of the inverse design (issue #5): 20 random achievable targets (p_max/G,
p_min/G) are designed with the chart, and the designed geometry is simulated with the model
(at the mesh the shipped study used); the thresholds should come back within 5 % of the
targets. Two processes.

    ./dev bench bench_roundtrip
"""

from __future__ import annotations

import time
import warnings
from snapbench.design.study import shell_pool

import numpy as np


def simulate_design(args):
    warnings.filterwarnings("ignore", module="felupe")
    from snapbench.design.geometry import Geometry
    from snapbench.design.shell import ShellModel, simulate, thresholds

    theta, ts, mesh = args
    t0 = time.perf_counter()
    r = thresholds(simulate(ShellModel(Geometry(theta, ts * 10), n_thick=mesh)))
    return r["p_max_over_g"], r["p_min_over_g"], time.perf_counter() - t0


def main(n: int = 20, seed: int = 1) -> None:
    from snapbench.design.chart import Chart

    chart = Chart.load()
    mesh = int(chart.provenance.get("mesh", 4))
    rng = np.random.default_rng(seed)
    targets = []
    while len(targets) < n:
        t, s = rng.uniform(*chart.theta_axis[[0, -1]]), rng.uniform(*chart.ts_axis[[0, -1]])
        a, b = float(chart.value("p_max", t, s)), float(chart.value("p_min", t, s))
        if np.isfinite(a) and np.isfinite(b) and b > 0.05 * a:
            targets.append((a, b))
    jobs, owners = [], []
    for k, (a, b) in enumerate(targets):
        for d in chart.invert(a, b):
            jobs.append((d.theta_deg, d.ts_over_ro, mesh))
            owners.append(k)
    with shell_pool(2) as pool:
        sims = list(pool.map(simulate_design, jobs))
    print(f"mesh {mesh} across (the study's); {len(jobs)} designs for {n} targets")
    print("| target p_max/G | target p_min/G | design (theta, t_s/r_o) | simulated p_max/G | "
          "error | simulated p_min/G | error | within 5 % |")
    print("|---|---|---|---|---|---|---|---|")
    good = 0
    for (th, ts, _), k, (pm, pn, _) in zip(jobs, owners, sims):
        a, b = targets[k]
        ea = (pm - a) / a if pm is not None else float("nan")
        eb = (pn - b) / b if pn is not None else float("nan")
        ok = abs(ea) <= 0.05 and abs(eb) <= 0.05
        good += ok
        print(f"| {a:.4f} | {b:.4f} | ({th:.2f}, {ts:.4f}) | "
              f"{'none' if pm is None else f'{pm:.4f}'} | {ea * 100:+.1f} % | "
              f"{'none' if pn is None else f'{pn:.4f}'} | {eb * 100:+.1f} % | "
              f"{'yes' if ok else 'no'} |")
    print(f"\n{good} of {len(jobs)} designs within 5 % on both thresholds")


if __name__ == "__main__":
    main()
