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


def estimate(v, p, method: str):
    strokes = T.split_strokes(*T.clean(v, p)[:2])
    out = {"loading": [], "unloading": []}
    for s in strokes:
        if method.startswith("quad"):
            half = None if method == "quadauto" else int(method[4:])
            ev = T.stroke_events(s, fit_half=half)
            iso = [e for e in ev if e.kind == "isobaric"]
            if iso:
                out[s.direction].append(iso[0].pressure_kpa)
            continue
        sgn = 1 if s.direction == "loading" else -1
        q = s.pressure_kpa if method == "raw" else T._smooth(s.pressure_kpa, 9)
        # first extremum: the one before the isochoric jump
        jumps = T._jumps(s.volume_ul, s.pressure_kpa, T.noise_level(s.pressure_kpa), -sgn)
        end = jumps[0] + 1 if jumps else q.size
        out[s.direction].append(float(np.max(q[:end] * sgn) * sgn))
    return np.mean(out["loading"]), np.mean(out["unloading"])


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
    # throughput
    v, p = record(2.0833, 0.0035, 0, cycles=13_100)  # 10^7 samples
    v, p = v[:10_000_000], p[:10_000_000]
    t0 = time.perf_counter()
    np.sum(v), np.sum(p)
    t_np = time.perf_counter() - t0
    t0 = time.perf_counter()
    T.analyze(v, p)
    t_an = time.perf_counter() - t0
    print(f"\nthroughput, {v.size:.1e} samples: numpy reduction over both arrays {t_np * 1e3:.0f} ms,"
          f" full analysis {t_an * 1e3:.0f} ms, ratio {t_an / t_np:.1f}")


if __name__ == "__main__":
    main()
