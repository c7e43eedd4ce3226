"""The coupled Fourier model (issue #9, part 2) where the axisymmetric path is left by a mode.

At each published point, the axisymmetric cycle at the default mesh with the Fourier-mode
check n = 1..4 (``simulate(modes=(1, 2, 3, 4), keep_states=True)``); the rule of
`admissible()`; then, for each stroke that the rule ends with a lost mode before its
extremum, `branch.follow()` traces it in the coupled model (harmonics 0, n, 2n, 3n; seed
r_o / 1000). Convergence at two strokes: one more harmonic (4n) and twice the seed. Cost:
each follow against the axisymmetric cycle of the same point, both timed in this run, one
job per core (pool of 2).

    ./dev bench bench_shell_coupled
"""

from __future__ import annotations

import time
import warnings

from bench_shell_published import PUBLISHED as POINTS

from snapbench.design.shell.study import shell_pool

# (theta_s, t_s/r_o): (p_max/G, p_min/G) of the paper
PUBLISHED = {(th, ts): (pmax, pmin) for th, ts, pmax, pmin in POINTS}
# the strokes bench_shell_admissible finds left by a mode before their extremum, and the
# variants of the convergence study
JOBS = [((46.0, 0.144), "infl", None, 1), ((37.8, 0.118), "infl", None, 1),
        ((37.8, 0.118), "defl", None, 1), ((39.7, 0.066), "infl", None, 1),
        ((50.5, 0.111), "infl", None, 1),
        ((39.7, 0.066), "infl", "more", 1), ((39.7, 0.066), "infl", None, 2),
        ((37.8, 0.118), "defl", "more", 1), ((37.8, 0.118), "defl", None, 2)]


def one(job):
    warnings.filterwarnings("ignore", module="felupe")
    from snapbench.design.shell.branch import SEED, follow
    from snapbench.design.shell.geometry import Geometry
    from snapbench.design.shell.model import ShellModel, simulate, thresholds

    (th, ts), stroke, variant, seed_x = job
    m = ShellModel(Geometry(th, ts * 10))
    t0 = time.perf_counter()
    c = simulate(m, modes=(1, 2, 3, 4), keep_states=True)
    t_cycle = time.perf_counter() - t0
    r = thresholds(c)
    n = c.asym[stroke][0] if stroke in c.asym else None
    if n is None:
        return r, t_cycle, None, None, m.material.g_kpa
    hs = (0, n, 2 * n, 3 * n, 4 * n) if variant == "more" else None
    try:
        b = follow(m, c, stroke, harmonics=hs, seed=seed_x * SEED)
    except Exception as e:  # reported in the table: a benchmark lists every job
        return r, t_cycle, None, f"{type(e).__name__}: {e}", m.material.g_kpa
    return r, t_cycle, b, None, m.material.g_kpa


def main() -> None:
    with shell_pool(2) as pool:
        results = pool.map(one, JOBS)  # in order, each as soon as it and those before are done
        print("| geometry | stroke | harmonics | seed / r_o | axisym. p/G | rule p/G (ended by) "
              "| coupled p/G | paper p/G | coupled end | snaps | largest amplitude / t_s "
              "| follow s | cycle s | ratio |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for job, (r, t_cycle, b, err, G) in zip(JOBS, results):
            (th, ts), stroke, variant, seed_x = job
            key = "max" if stroke == "infl" else "min"
            paper = PUBLISHED[(th, ts)][0 if stroke == "infl" else 1]
            axi, rule = r[f"p_{key}_over_g"], r[f"p_{key}_rule_over_g"]
            why = r[f"rule_{stroke}"]
            head = (f"| ({th:g}°, {ts:g}) | {stroke} | "
                    f"{'—' if b is None else ', '.join(map(str, b.harmonics))} | {seed_x * 1e-3:g} | "
                    f"{axi:.4f} | {rule:.4f} ({why}) |")
            if b is None:
                print(f"{head} — | {paper:.4f} | {err or 'no mode lost'} | | | | {t_cycle:.0f} | |",
                      flush=True)
                continue
            print(f"{head} {b.p_threshold / G:.4f} | {paper:.4f} | {b.end} | "
                  f"{len(b.snaps)} | {b.amplitude.max() / (ts * 10):.2f} | {b.seconds:.0f} | "
                  f"{t_cycle:.0f} | {b.seconds / t_cycle:.1f}× |", flush=True)


if __name__ == "__main__":
    main()
