"""The admissible-path rule (issue #9, part 1) at the four published points.

Each point's whole cycle at the default mesh, its states checked against the Fourier modes
n = 1..N (N = 4 and 8: the convergence in N), then the thresholds under the rule
(`design.shell.model.admissible`: a stroke leaves its first branch at its first fold or its
first state that crosses itself, strains beyond the material's break or loses stability to a
mode) beside today's axisymmetric thresholds and the paper's, with what ended each branch and
where the cycle's largest principal log strain is (S4.4: 0.37 at (46 deg, 0.144)). Pool of 2.

    ./dev bench bench_shell_admissible
"""

from __future__ import annotations

import time
import warnings

from bench_shell_published import PUBLISHED  # (theta_s, t_s/r_o, p_max/G, p_min/G)

from snapbench.design.shell.study import shell_pool



def one(job):
    warnings.filterwarnings("ignore", module="felupe")
    from snapbench.design.shell.geometry import Geometry
    from snapbench.design.shell.model import ShellModel, simulate, thresholds

    (th, ts, _, _), n_max = job
    t0 = time.perf_counter()
    c = simulate(ShellModel(Geometry(th, ts * 10)), modes=tuple(range(1, n_max + 1)))
    return thresholds(c), time.perf_counter() - t0


def main() -> None:
    jobs = [(pt, n) for n in (4, 8) for pt in PUBLISHED]
    with shell_pool(2) as pool:
        results = dict(zip(jobs, pool.map(one, jobs)))
    print("| geometry | N | p_max/G axisym. | rule | paper | p_max ended by | p_min/G axisym. "
          "| rule | paper | p_min ended by | max log strain | where (stroke, V/r_o³, z/r_o, "
          "r/r_o) | s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    f = lambda x: "—" if x is None else f"{x:.4f}"  # noqa: E731
    for (pt, n), (r, s) in results.items():
        th, ts, pmax, pmin = pt
        where = (f"{r['strain_max_stroke']}, {r['strain_max_v_over_ro3']:.2f}, "
                 f"{r['strain_max_z_over_ro']:+.2f}, {r['strain_max_r_over_ro']:.2f}"
                 if r["strain_max_stroke"] else "—")
        print(f"| ({th:g}°, {ts:g}) | {n} | {f(r['p_max_over_g'])} | "
              f"{f(r['p_max_rule_over_g'])} | {pmax:.4f} | {r['rule_infl']} | "
              f"{f(r['p_min_over_g'])} | {f(r['p_min_rule_over_g'])} | {pmin:.4f} | "
              f"{r['rule_defl']} | {r['strain_max']:.2f} | {where} | {s:.0f} |", flush=True)


if __name__ == "__main__":
    main()
