"""Table S5's six piano actuators, each simulated directly (not read off the chart).

Whole cycles at the default mesh (that of `design simulate`) on a pool of 2: each geometry's
thresholds at PDMS (G = 701 kPa), the orderings s_max and s_min they give against the paper's
(S7.4: s_max G4 A4 D4 B4 C5 D5, s_min D4 G4 A4 B4 C5 D5), the cycle's closure and seconds,
and any snap that landed stalled beside a soft mode (model._Tracer._stalled; issue #9 found
D4's last deflation snap there). Then the same at the four published points, the most
failed rests of any snap that came to rest (what ``STALLED_RESTS`` must stay above), and at
two of them the cycle without the stalled landing, which must be the same to the last digit.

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
    from snapbench.design.shell import model as M
    from snapbench.design.shell.geometry import Geometry

    name, (th, ts), stalled_rests = item
    M.STALLED_RESTS = stalled_rests
    worst, failed = [0], [0]
    rest, snap = M._Tracer._rest, M._Tracer.snap

    def counted_rest(self, u, p, vt):
        r = rest(self, u, p, vt)
        failed[0] += r is None
        return r

    def counted_snap(self, s, dv, max_steps=2000):
        failed[0], k = 0, len(self.stalled)
        r = snap(self, s, dv, max_steps)
        if len(self.stalled) == k:
            worst[0] = max(worst[0], failed[0])
        return r

    M._Tracer._rest, M._Tracer.snap = counted_rest, counted_snap
    t0 = time.perf_counter()
    try:
        c = M.simulate(M.ShellModel(Geometry(th, ts * 10)))
    except Exception as e:  # noqa: BLE001 - a failed cycle is a result to report
        return name, None, f"{type(e).__name__}: {e}", time.perf_counter() - t0
    finally:
        M._Tracer._rest, M._Tracer.snap = rest, snap
    stalled = [n for n in c.notes if "stalled" in n]
    r = M.thresholds(c)
    key = (r["p_max_over_g"], r["p_min_over_g"], c.closure_error, c.steps, c.newton)
    return name, (r, c.closure_error, stalled, worst[0], key), None, time.perf_counter() - t0


def main() -> None:
    from bench_shell_published import PUBLISHED

    from snapbench.design.shell.model import STALLED_RESTS

    g = MATERIALS["pdms"]
    points = [(k, v, STALLED_RESTS) for k, v in TABLE_S5.items()]
    points += [(f"({th}°, {ts})", (th, ts), STALLED_RESTS) for th, ts, _, _ in PUBLISHED]
    baseline = [(f"({th}°, {ts}) never landed stalled", (th, ts), 10 ** 9)
                for th, ts, _, _ in PUBLISHED[:2]]
    with shell_pool(2) as pool:
        results = {r[0]: r for r in pool.map(one, points + baseline)}
    print("| actuator | θ_s, t_s/r_o | p_max kPa | p_min kPa | closure | stalled snaps | "
          "most failed rests | seconds |")
    print("|---|---|---|---|---|---|---|---|")
    pm, pn = {}, {}
    for name, (th, ts), _ in points:
        _, res, err, s = results[name]
        if res is None:
            print(f"| {name} | {th}°, {ts} | failed: {err} | | | | | {s:.0f} |")
            continue
        r, closure, stalled, worst, _ = res
        if name in TABLE_S5:
            pm[name], pn[name] = r["p_max_over_g"] * g, r["p_min_over_g"] * g
        print(f"| {name} | {th}°, {ts} | {r['p_max_over_g'] * g:.2f} | "
              f"{r['p_min_over_g'] * g:.2f} | {closure:.1e} | {len(stalled)} | {worst} | "
              f"{s:.0f} |")
    if len(pm) == len(TABLE_S5):
        s_max, s_min = sorted(pm, key=pm.get), sorted(pn, key=pn.get)
        print(f"\ns_max {' '.join(s_max)} (paper {' '.join(PAPER_S_MAX)}): "
              f"{'same' if s_max == PAPER_S_MAX else 'differs'}")
        print(f"s_min {' '.join(s_min)} (paper {' '.join(PAPER_S_MIN)}): "
              f"{'same' if s_min == PAPER_S_MIN else 'differs'}")
    for name, (th, ts), _ in baseline:
        a, b = results[name][1], results[f"({th}°, {ts})"][1]
        same = a is not None and b is not None and a[4] == b[4]
        print(f"({th}°, {ts}) without the stalled landing: "
              f"{'identical (p_max, p_min, closure, steps, Newton)' if same else 'DIFFERENT'}")


if __name__ == "__main__":
    main()
