"""Run time against error of the p_max / p_min extraction methods, and analysis throughput.

Methods, on the same simulated records (5 cycles, the synthetic 13.29 / 4.28 kPa actuator):
raw extremum, smoothed extremum, and the quadratic apex with several half-widths, across noise
levels and step sizes. Error is |estimate - truth| / truth, averaged over seeds. Then the full
analysis of 10^7 samples side by side with one numpy reduction pass over the same arrays.

    ./dev bench bench_thresholds
"""

from __future__ import annotations

import time

import numpy as np

import snapbench.analysis.thresholds as T
from snapbench.analysis import _scan
from snapbench.mocks.physics import ActuatorModel, synthetic_curve

CURVE = synthetic_curve(13.29, 4.28)
TRUE_MAX, TRUE_MIN = CURVE.p_max, CURVE.p_min


def record(step: float, noise: float, seed: int, cycles: int = 5):
    a = ActuatorModel(CURVE, mullins=0, viscous_kpa_s_per_ul=0)
    up = np.arange(0, 800, step)
    v = np.concatenate([np.concatenate([up, up[::-1]]) for _ in range(cycles)])
    p, _ = a.respond_volume(v, np.zeros(v.size))
    p = p + np.random.default_rng(seed).normal(0, noise, v.size)
    return v, np.round(p / 0.01526) * 0.01526


def _smooth(p: np.ndarray, w: int) -> np.ndarray:
    pad = np.pad(p, (w // 2, w - 1 - w // 2), mode="edge")
    return np.convolve(pad, np.ones(w) / w, mode="valid")


def estimate(v, p, method: str):
    """Mean p_max and p_min over the record's cycles by one extraction method."""
    if method.startswith("quad"):
        half = None if method == "quadauto" else int(method[4:])
        r = T.analyze(v, p, per_cycle="columns", fit_half=half)
        return r["p_max_kpa"], r["p_min_kpa"]
    out = {1: [], -1: []}
    v, p, st, ev = T.scan(v, p, events=False)
    for a, b, d, _, _, _, jump in st.tolist():
        # the first extremum: the one before the isochoric jump
        end = a + int(ev[jump, _scan.I0]) + 1 if jump >= 0 else b + 1
        q = p[a:end] if method == "raw" else _smooth(p[a:b + 1], 9)[:end - a]
        out[d].append(float(np.max(q * d) * d))
    return np.mean(out[1]), np.mean(out[-1])


def best_of(f, repeats: int = 7) -> float:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return min(ts)


def main() -> None:
    methods = ["raw", "smooth9", "quad2", "quad3", "quad5", "quad8", "quadauto"]
    print("| step µL | noise kPa | method | p_max error % | p_min error % | ms per record |")
    print("|---|---|---|---|---|---|")
    for step in (2.0833, 8.333):
        for noise in (0.0035, 0.03):
            recs = [record(step, noise, s) for s in range(5)]
            for m in methods:
                t0 = time.perf_counter()
                est = [estimate(v, p, m) for v, p in recs]
                ms = (time.perf_counter() - t0) / len(recs) * 1e3
                emax = np.mean([abs(a - TRUE_MAX) / TRUE_MAX for a, _ in est]) * 100
                emin = np.mean([abs(b - TRUE_MIN) / TRUE_MIN for _, b in est]) * 100
                print(f"| {step:.2f} | {noise} | {m} | {emax:.3f} | {emin:.3f} | {ms:.1f} |")
    # throughput: the same 10^7 samples, best of 7 for each, interleaved in one run
    v, p = record(2.0833, 0.0035, 0, cycles=13_100)
    v, p = v[:10_000_000].copy(), p[:10_000_000].copy()
    T.analyze(v[:100_000], p[:100_000])  # compiled (or loaded from numba's cache) here
    t_np = best_of(lambda: (np.sum(v), np.sum(p)))
    t_cols = best_of(lambda: T.analyze(v, p, per_cycle="columns"))
    t_dicts = best_of(lambda: T.analyze(v, p), repeats=3)
    parallel_min = T.PARALLEL_MIN
    T.PARALLEL_MIN = 1 << 62
    t_one = best_of(lambda: T.analyze(v, p, per_cycle="columns"))
    T.PARALLEL_MIN = parallel_min
    r = T.analyze(v, p, per_cycle="columns")
    print(f"\nthroughput, {v.size:.0e} samples ({len(r['cycles']['p_max_kpa'])} cycles), "
          f"time / one numpy reduction pass over both arrays (np.sum(v), np.sum(p)):")
    print("| analysis | ratio |\n|---|---|")
    print(f"| thresholds, statistics and per-cycle columns, {T._workers()} cores | "
          f"{t_cols / t_np:.2f} |")
    print(f"| the same on one core | {t_one / t_np:.2f} |")
    print(f"| with the per-cycle values as a list of dicts (the JSON shape) | "
          f"{t_dicts / t_np:.2f} |")


if __name__ == "__main__":
    main()
