"""Acquisition isolation: a real-time PV run at 90 µL/s without the live window, with it, and
with its GUI thread frozen for 2 s mid-run, side by side in one run; and, as the contrast
that shows the measure can see a stall, a thread of the run's own process kept busy for 2 s
(what a GUI thread in-process would cost: the GIL is shared).

The simulated rig runs in real time (the wall clock, a bounded DAQ buffer that overflows if
the host falls behind), so the host's timing is what is measured. For every pump step,
lateness = wall time at which the step's sample reaches the engine's sinks minus the end of
the step's averaging window (the earliest the sample could exist); the engine's sinks are the
progress bar, the live feed and this probe, last. "Lost" counts steps of a stroke with no
sample (a dropped step, or a run stopped by an overwritten DAQ buffer).

    QT_QPA_PLATFORM=offscreen ./dev bench bench_live_isolation
"""

from __future__ import annotations

import os
import tempfile
import threading
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import numpy as np  # noqa: E402

from snapbench.instruments.config import builtin_sim  # noqa: E402
from snapbench.mocks import daqmx  # noqa: E402
from snapbench.live.launch import start  # noqa: E402
from snapbench.records import runfile  # noqa: E402
from snapbench.protocols.engine import Answers  # noqa: E402
from snapbench.protocols.pv import PVParams  # noqa: E402
from snapbench.protocols.runner import run_pv  # noqa: E402

PARAMS = PVParams(volume_ul=300.0, rate_ul_s=90.0, cycles=2, draw_ul=700.0, settle_s=0.0,
                  precondition_max=2)
STALL = "2@14"  # 2 s, 14 s after the window opened: inside the preconditioning strokes
IN_PROCESS = "busy thread in the run's process (contrast)"


class Probe:
    """The host's lag, step by step: when each step's sample reached the sinks (wall), and
    when the DAQ data it needs existed (the end of the simulated DAQ read that delivered it,
    on the rig clock, which is the wall clock from the rig's start)."""

    def __init__(self) -> None:
        self.arrivals: list[tuple[float, float]] = []  # (step t_s, monotonic)
        self.reads: list[tuple[float, float, float]] = []  # (data end, rig now, monotonic)

    def __call__(self, ev: dict) -> None:
        if ev["type"] == "sample":
            self.arrivals.append((ev["t_s"], time.monotonic()))

    def install(self):
        """Time every DAQ read of the simulated NI 9215 (the device side of the stream)."""
        orig = daqmx.Task._read
        probe = self

        def timed(task, data, n, timeout):
            end = task._t0 + (task._k + n - 1) / task._rate
            got = orig(task, data, n, timeout)
            probe.reads.append((end, task._rig.clock.now(), time.monotonic()))
            return got

        daqmx.Task._read = timed
        return lambda: setattr(daqmx.Task, "_read", orig)

    def lags(self, period_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(lag of each step's sample after its data existed, lag of each DAQ read's return
        after its last sample), s."""
        reads = np.array(self.reads)
        offset = float(np.median(reads[:, 2] - reads[:, 1]))  # monotonic minus rig clock
        ends = reads[:, 0]
        steps = np.array(self.arrivals)
        need = steps[:, 0] + period_s  # the step's averaging window ends within its period
        k = np.minimum(np.searchsorted(ends, need - 1e-9), ends.size - 1)
        step_lag = (steps[:, 1] - offset) - ends[k]
        return step_lag, reads[:, 1] - reads[:, 0]


def run(condition: str, folder: Path) -> dict:
    out = folder / f"{condition}.h5"
    probe = Probe()
    link = None
    if condition not in ("no window", IN_PROCESS):
        env = {"SNAPBENCH_LIVE_STALL": STALL} if condition == "window, stalled 2 s" else {}
        link = start(print, extra_env=env)
        if link is None:
            raise SystemExit("no window could start")
    sinks = [link, probe] if link else [probe]
    if condition == IN_PROCESS:
        # the contrast: a GUI thread in the run's own process, busy (Python) for 2 s; the
        # GIL it holds in 5 ms slices is the acquisition's too
        stall, after = (float(x) for x in STALL.split("@"))

        def busy():
            time.sleep(after)
            end = time.perf_counter() + stall
            while time.perf_counter() < end:
                pass

        threading.Thread(target=busy, daemon=True).start()
    undo = probe.install()
    viewer = "-"
    behind = [0]
    if link is not None:
        def watch():  # how far the window fell behind: the stall happened, mid-run
            while not link.feed.finished:
                behind[0] = max(behind[0], link.feed.behind())
                time.sleep(0.05)

        threading.Thread(target=watch, daemon=True).start()
    try:
        o = run_pv(out, builtin_sim(), PARAMS, answers=Answers(yes=True),
                   sim_options={"virtual": False}, progress=False, sinks=sinks,
                   controls=[link] if link else [])
    finally:
        undo()
        if link is not None:
            viewer = link.feed.viewer
            link.finish()
    run_ = runfile.read(out)
    s = run_.samples
    ul = builtin_sim().pump.ul_per_step
    expected = sum(round(abs(e["data"]["volume_ul"]) / ul) for e in run_.events
                   if e["kind"] == "stroke_start" and e["data"]["phase"] in (0, 1))
    step_lag, read_lag = probe.lags(ul / PARAMS.rate_ul_s)
    q = lambda a, x: float(np.percentile(a, x))  # noqa: E731
    return {"status": o.status, "steps": int((s["phase"] != 2).sum()), "expected": expected,
            "p50": q(step_lag, 50), "p99": q(step_lag, 99), "max": float(step_lag.max()),
            "read_p99": q(read_lag, 99), "read_max": float(read_lag.max()), "viewer": viewer,
            "behind": behind[0]}


def main() -> None:
    ul = builtin_sim().pump.ul_per_step
    print(f"# real-time PV run on the simulated rig: {PARAMS.rate_ul_s:g} µL/s "
          f"({1e3 * ul / PARAMS.rate_ul_s:.1f} ms per step), {PARAMS.volume_ul:g} µL strokes, "
          f"the GUI stalled {STALL.replace('@', ' s at ')} s; lag (ms) of each step's sample "
          "after its data existed, and of each DAQ read's return after its last sample")
    print("| condition | window | status | steps / expected | step lag p50 | p99 | max "
          "| DAQ read lag p99 | max | window behind, rows |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as d:
        rows = {}
        for cond in ("no window", "window", "window, stalled 2 s", IN_PROCESS):
            r = rows[cond] = run(cond, Path(d))
            print(f"| {cond} | {r['viewer']} | {r['status']} | {r['steps']} / {r['expected']} "
                  f"| {1e3 * r['p50']:.2f} | {1e3 * r['p99']:.2f} | {1e3 * r['max']:.2f} "
                  f"| {1e3 * r['read_p99']:.2f} | {1e3 * r['read_max']:.2f} "
                  f"| {r['behind'] if r['viewer'] != '-' else '-'} |", flush=True)
    base = rows["no window"]
    for cond in ("window", "window, stalled 2 s", IN_PROCESS):
        r = rows[cond]
        print(f"{cond}: step lag p99 {r['p99'] / base['p99']:.2f}x and max "
              f"{r['max'] / base['max']:.2f}x the run without a window; lost steps "
              f"{r['expected'] - r['steps']}")


if __name__ == "__main__":
    main()
