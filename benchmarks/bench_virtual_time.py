"""Virtual time: a simulated hour of stepwise inflation and deflation, against real time.

The real drivers (pyfirmata2 on a pty, the transducer driver on the simulated DAQmx layer) run
PV strokes of ±600 µL at 50 µL/s with a mains-rejecting average per 2.1 µL step, for one hour
of rig time in virtual time; the same loop in real time for a few seconds is the baseline.
Reported: rig seconds per wall second for both, measured in the same run.

    ./dev bench bench_virtual_time [--hours 1]
"""

from __future__ import annotations

import argparse
import time

from snapbench.instruments.config import builtin_sim
from snapbench.instruments.rig import open_rig


def cycles(rig, until_s: float) -> int:
    steps = 0
    while rig.clock.now() < until_s:
        steps += len(rig.stroke(600.0, 50.0))
        steps += len(rig.stroke(-600.0, 50.0))
    return steps


def measure(virtual: bool, rig_seconds: float) -> tuple[float, float, int]:
    with open_rig(builtin_sim(), sim_options={"virtual": virtual}) as rig:
        rig.sim.set_stopcock("reservoir")
        rig.pump.draw(2000.0, 90.0)
        rig.sim.set_stopcock("pump")
        rig.mark_volume_zero()
        t_rig0 = rig.clock.now()
        w0 = time.perf_counter()
        if virtual:
            steps = cycles(rig, t_rig0 + rig_seconds)
        else:
            steps = len(rig.stroke(rig_seconds * 50.0, 50.0))
        wall = time.perf_counter() - w0
        return rig.clock.now() - t_rig0, wall, steps


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--real-seconds", type=float, default=3.0)
    args = ap.parse_args()
    rv, wv, sv = measure(True, args.hours * 3600)
    rr, wr, sr = measure(False, args.real_seconds)
    print("| clock | rig time s | wall s | steps | rig s per wall s |")
    print("|---|---|---|---|---|")
    print(f"| real (baseline) | {rr:.1f} | {wr:.1f} | {sr} | {rr / wr:.2f} |")
    print(f"| virtual | {rv:.0f} | {wv:.1f} | {sv} | {rv / wv:.0f} |")
    print(f"\nvirtual/real speed ratio: {(rv / wv) / (rr / wr):.0f}x")


if __name__ == "__main__":
    main()
