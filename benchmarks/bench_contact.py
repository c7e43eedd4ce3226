"""Does the missing self-contact explain our p_min (S4.5)? Side by side in one run.

Part 1: whole cycles at the four published geometries at 4 across (the shipped study's mesh),
without and with the self-contact penalty (``ShellModel(contact=True)``, design/_contact.py):
p_max/G, p_min/G, the share of deflation states whose cavity surface crosses itself, and the
run-time ratio. Part 2: (46 deg, 0.144) at 4 across with elements 3, 2 and 1 times as long
as thick along the shell, without and with contact: p_min's dependence on the element length
along the shell, which the thickness study (bench_shell) does not vary.

Two processes, one thread each, a pair (without, with) per task so that both halves of a
ratio ran on the same core.

    ./dev bench bench_contact
"""

from __future__ import annotations

import time
import warnings

from bench_shell_published import PUBLISHED
from snapbench.design.study import shell_pool


def pair(task):
    """The same cycle without and with contact: [(thresholds, crossing share, seconds,
    error)] for each."""
    warnings.filterwarnings("ignore", module="felupe")
    from snapbench.design.geometry import Geometry
    from snapbench.design.shell import ShellModel, SolverError, simulate, thresholds

    th, ts, n_thick, aspect = task
    out = []
    for contact in (False, True):
        model = ShellModel(Geometry(th, ts * 10), n_thick=n_thick, aspect=aspect,
                           contact=contact)
        t0 = time.perf_counter()
        try:
            c = simulate(model)
        except SolverError as e:
            out.append((None, None, time.perf_counter() - t0, str(e)))
            continue
        share = float(c.defl["fold"].mean()) if c.defl["fold"].size else 0.0
        out.append((thresholds(c), share, time.perf_counter() - t0, None))
    return out


def fmt(r, key):
    return "—" if r is None or r[key] is None else f"{r[key]:.4f}"


def row(label, res):
    (r0, f0, s0, e0), (r1, f1, s1, e1) = res
    cells = [label]
    for r, f, e in ((r0, f0, e0), (r1, f1, e1)):
        if e is not None:
            cells += ["failed", "—", "—"]
            continue
        cells += [fmt(r, "p_max_over_g"), fmt(r, "p_min_over_g"), f"{f:.2f}"]
    cells.append(f"{s1 / s0:.2f}" if e0 is None and e1 is None else "—")
    print("| " + " | ".join(cells) + " |")
    for e in (e0, e1):
        if e is not None:
            print(f"|   ({e}) |")


def main() -> None:
    part1 = [(th, ts, 4, 3.0) for th, ts, _, _ in PUBLISHED]
    part2 = [(46.0, 0.144, 4, a) for a in (2.0, 1.0)]
    with shell_pool(2) as pool:
        results = list(pool.map(pair, part1 + part2))
    head = ("| {} | p_max/G | p_min/G | crossing share | p_max/G | p_min/G | crossing share | "
            "time with / without |")
    print("Part 1: 4 across, elements 3x as long as thick; without contact, then with")
    print(head.format("geometry (published p_min/G)"))
    print("|---|---|---|---|---|---|---|---|")
    for (th, ts, _, pmin), res in zip(PUBLISHED, results):
        row(f"({th}°, {ts}) ({pmin})", res)
    print()
    print("Part 2: (46°, 0.144), 4 across; element length along the shell / thickness")
    print(head.format("length / thickness"))
    print("|---|---|---|---|---|---|---|---|")
    row("3", results[0])
    for (_, _, _, a), res in zip(part2, results[len(part1):]):
        row(f"{a:g}", res)


if __name__ == "__main__":
    main()
