"""Table S5's six piano actuators, each simulated directly (not read off the chart).

Whole cycles at the default mesh (that of `design simulate`) on a pool of 2: each geometry's
thresholds at PDMS (G = 701 kPa), the orderings s_max and s_min they give against the paper's
(S7.4: s_max G4 A4 D4 B4 C5 D5, s_min D4 G4 A4 B4 C5 D5), the cycle's closure and seconds,
and any snap that landed stalled beside a soft mode (model._Tracer._stalled; issue #9 found
D4's last deflation snap there).

    ./dev bench bench_shell_table_s5
"""

from __future__ import annotations

import time
import warnings

from snapbench.design.demonstrator import MATERIALS, TABLE_S5
from snapbench.design.shell.study import shell_pool

PAPER_S_MAX = ["G4", "A4", "D4", "B4", "C5", "D5"]
PAPER_S_MIN = ["D4", "G4", "A4", "B4", "C5", "D5"]


def one(item):
    warnings.filterwarnings("ignore", module="felupe")
    from snapbench.design.shell.geometry import Geometry
    from snapbench.design.shell.model import ShellModel, simulate, thresholds

    name, (th, ts) = item
    t0 = time.perf_counter()
    try:
        c = simulate(ShellModel(Geometry(th, ts * 10)))
    except Exception as e:  # noqa: BLE001 - a failed cycle is a result to report
        return name, None, f"{type(e).__name__}: {e}", time.perf_counter() - t0
    stalled = [n for n in c.notes if "stalled" in n]
    return name, (thresholds(c), c.closure_error, stalled), None, time.perf_counter() - t0


def main() -> None:
    g = MATERIALS["pdms"]
    with shell_pool(2) as pool:
        results = list(pool.map(one, TABLE_S5.items()))
    print("| note | θ_s, t_s/r_o | p_max kPa | p_min kPa | closure | stalled snaps | seconds |")
    print("|---|---|---|---|---|---|---|")
    pm, pn = {}, {}
    for name, res, err, s in results:
        th, ts = TABLE_S5[name]
        if res is None:
            print(f"| {name} | {th}°, {ts} | failed: {err} | | | | {s:.0f} |")
            continue
        r, closure, stalled = res
        pm[name], pn[name] = r["p_max_over_g"] * g, r["p_min_over_g"] * g
        print(f"| {name} | {th}°, {ts} | {pm[name]:.2f} | {pn[name]:.2f} | {closure:.1e} | "
              f"{len(stalled)} | {s:.0f} |")
    if len(pm) == len(TABLE_S5):
        s_max, s_min = sorted(pm, key=pm.get), sorted(pn, key=pn.get)
        print(f"\ns_max {' '.join(s_max)} (paper {' '.join(PAPER_S_MAX)}): "
              f"{'same' if s_max == PAPER_S_MAX else 'differs'}")
        print(f"s_min {' '.join(s_min)} (paper {' '.join(PAPER_S_MIN)}): "
              f"{'same' if s_min == PAPER_S_MIN else 'differs'}")


if __name__ == "__main__":
    main()
