"""Mains rejection: per-step pressure error of whole-period averaging vs a plain mean over the step.

The same simulated signal (the paper's noise: 15.2 Pa counts, white noise, 50 Hz pickup,
drift) is averaged both ways on the same samples, step by step, during one inflation stroke at
16, 50 and 90 µL/s. The truth is the noise-free pressure averaged over the step.

    ./dev bench bench_mains
"""

from __future__ import annotations

import numpy as np

from snapbench.instruments.config import builtin_sim
from snapbench.instruments.rig import open_rig
from snapbench.mocks.rig import Noise


def run(rate: float, mains_kpa: float = 0.5) -> tuple[float, float, int]:
    noise = Noise(white_kpa=0.05, mains_kpa=mains_kpa, drift_kpa_per_h=0.05, seed=11)
    with open_rig(builtin_sim(), sim_options={"noise": noise}) as rig:
        rig.sim.set_stopcock("reservoir")
        rig.pump.draw(1000.0, 90.0)
        rig.sim.set_stopcock("pump")
        rig.mark_volume_zero()
        rig.transducer.zero()
        move = rig.pump.start(400.0, rate)
        prev = move.t_start
        err_ours, err_plain = [], []
        for t in move.step_times():
            ours = rig.transducer.average(prev, t).mean_kpa
            plain = rig.transducer.average(prev, t, mains_reject=False).mean_kpa
            grid = np.linspace(prev, t, 64, endpoint=False) + (t - prev) / 128
            truth = float(np.mean(rig.sim.noise_free_pressure(grid))) + noise.offset_kpa
            truth -= rig.transducer.cfg.gain_kpa_per_v * (rig.transducer.offset_v
                                                           - rig.transducer.cfg.offset_v)
            err_ours.append(ours - truth)
            err_plain.append(plain - truth)
            prev = t
        rig.pump.wait()
    rms = lambda e: float(np.sqrt(np.mean(np.square(e))))  # noqa: E731
    return rms(err_ours), rms(err_plain), len(err_ours)


def main() -> None:
    print("# per-step pressure error (RMS over one 400 µL stroke), 0.5 kPa of 50 Hz pickup")
    print("| flow µL/s | step ms | whole-period average kPa | plain mean kPa | ratio |")
    print("|---|---|---|---|---|")
    for rate in (16.0, 50.0, 90.0):
        ours, plain, n = run(rate)
        step_ms = 1000 * 2.0833 / rate
        print(f"| {rate:.0f} | {step_ms:.0f} | {ours:.4f} | {plain:.4f} | {plain / ours:.1f} |")


if __name__ == "__main__":
    main()
