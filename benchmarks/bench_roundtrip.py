"""Round trip of the inverse design (issue #5): 20 random achievable targets (p_max/G,
p_min/G) are read off the chart and designed with it (every intersection), and each design is
simulated with the model at the mesh the shipped study used; the thresholds should come back
within 5 % of the targets. The same run then refines each design against the model
(``design invert --refine``: Broyden steps from the chart's slopes, to within 1 %), so the
chart alone and the chart with the model in the loop are side by side: the chart's design is
the refinement's first simulation. Two processes.

    ./dev bench bench_roundtrip
"""

from __future__ import annotations

import time

import numpy as np


def main(n: int = 20, seed: int = 1) -> None:
    from snapbench.design.chart import Chart
    from snapbench.design.refine import refine_designs

    chart = Chart.load()
    mesh = int(chart.provenance.get("mesh", 4))
    rng = np.random.default_rng(seed)
    targets = []
    while len(targets) < n:
        t, s = rng.uniform(*chart.theta_axis[[0, -1]]), rng.uniform(*chart.ts_axis[[0, -1]])
        a, b = float(chart.value("p_max", t, s)), float(chart.value("p_min", t, s))
        if np.isfinite(a) and np.isfinite(b) and b > 0.05 * a:
            targets.append((a, b))
    pairs = [(d, tgt) for tgt in targets for d in chart.invert(*tgt)]
    t0 = time.perf_counter()
    refined = refine_designs(chart, pairs, workers=2)
    wall = time.perf_counter() - t0
    print(f"mesh {mesh} across (the study's); {len(pairs)} designs for {n} targets")
    print("| target p_max/G | target p_min/G | chart's design (theta, t_s/r_o) | simulated "
          "p_max/G | error | simulated p_min/G | error | refined design | cycles | p_max "
          "error | p_min error |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")

    def err(x, t):
        return float("nan") if x is None else (x - t) / t

    def pct(e):
        return "none" if not np.isfinite(e) else f"{e * 100:+.1f} %"

    chart_ok = ref_ok = 0
    for (d, (a, b)), r in zip(pairs, refined):
        th0, ts0, pm0, pn0 = (r.history[0] if r.history
                              else (d.theta_deg, d.ts_over_ro, None, None))
        e0 = (err(pm0, a), err(pn0, b))
        e1 = (err(r.p_max_over_g, a), err(r.p_min_over_g, b))
        chart_ok += all(abs(e) <= 0.05 for e in e0)
        ref_ok += all(abs(e) <= 0.05 for e in e1)
        print(f"| {a:.4f} | {b:.4f} | ({th0:.2f}, {ts0:.4f}) | "
              f"{'none' if pm0 is None else f'{pm0:.4f}'} | {pct(e0[0])} | "
              f"{'none' if pn0 is None else f'{pn0:.4f}'} | {pct(e0[1])} | "
              f"({r.theta_deg:.2f}, {r.ts_over_ro:.4f}) | {r.iterations} | {pct(e1[0])} | "
              f"{pct(e1[1])}{'' if r.converged else ' (' + r.reason + ')'} |")
    cycles = sum(r.iterations for r in refined)
    print(f"\nchart alone: {chart_ok} of {len(pairs)} designs within 5 % on both thresholds; "
          f"refined against the model: {ref_ok} of {len(pairs)} "
          f"({sum(r.converged for r in refined)} converged: within 1 %, or 1e-5 G of a p_min near "
          f"zero), "
          f"{cycles} cycles in all ({cycles / len(pairs):.1f} per design), {wall:.0f} s wall")


if __name__ == "__main__":
    main()
