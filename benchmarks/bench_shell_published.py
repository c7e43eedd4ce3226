"""The shell model against every number the paper publishes for it (S4, Fig. 3B, S6.1).

Whole cycles at the four published geometries at the default mesh (that of `design simulate`),
on a pool of 2 processes; prints our value, the published one and whether it is
within the issue's tolerance (p_max/G 10 %, p_min/G 0.005).

    ./dev bench bench_shell_published
"""

from __future__ import annotations

import time
import warnings
from concurrent.futures import ProcessPoolExecutor

PUBLISHED = [  # (theta_s, t_s/r_o, p_max/G, p_min/G)
    (46.0, 0.144, 0.0507, 0.0163),
    (37.8, 0.118, 0.024, 0.012),
    (39.7, 0.066, 0.0090, 0.0),
    (50.5, 0.111, 0.0356, 0.0),
]


def one(point):
    warnings.filterwarnings("ignore", module="felupe")
    from snapbench.design.geometry import Geometry
    from snapbench.design.shell import ShellModel, simulate, thresholds

    th, ts, _, _ = point
    t0 = time.perf_counter()
    c = simulate(ShellModel(Geometry(th, ts * 10)))
    return thresholds(c), c.closure_error, time.perf_counter() - t0


def main() -> None:
    with ProcessPoolExecutor(2) as pool:
        results = list(pool.map(one, PUBLISHED))
    print("| geometry | p_max/G | published | error | within 10 % | p_min/G | published | "
          "difference | within 0.005 | closure | seconds |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for (th, ts, pmax, pmin), (r, closure, s) in zip(PUBLISHED, results):
        e = (r["p_max_over_g"] - pmax) / pmax
        if r["p_min_over_g"] is None:
            pm, d, ok = "none", "—", "no"
        else:
            pm, d = f"{r['p_min_over_g']:.4f}", r["p_min_over_g"] - pmin
            ok = "yes" if abs(d) <= 0.005 else "no"
            d = f"{d:+.4f}"
        print(f"| ({th}°, {ts}) | {r['p_max_over_g']:.4f} | {pmax} | {e * 100:+.1f} % | "
              f"{'yes' if abs(e) <= 0.10 else 'no'} | {pm} | {pmin} | {d} | {ok} | "
              f"{closure:.1e} | {s:.0f} |")


if __name__ == "__main__":
    main()
