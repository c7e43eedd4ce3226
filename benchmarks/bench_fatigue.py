"""The 50,000-cycle fatigue campaign (S3.4) on the simulated rig, against real time and
against host-timed loading.

* campaign: `snapbench run fatigue --rig sim --cycles N --out ... --yes` as a user runs it
  (11 characterisations with their hour of rest at the default N = 50,000), timed in wall
  seconds; the rig clock's span from the run file gives the ratio to real time;
* baseline, in the same run: the loading as a host-timed loop would do it, through the same
  drivers on the same simulated rig: one valve setpoint per 10 ms sample of the trapezoid and
  a transducer average per setpoint (at 10 kHz), for a few cycles; reported per cycle beside
  the campaign's loading per cycle (DAQ-timed trapezoid, blocks of ten cycles at 250 Hz).

    ./dev bench bench_fatigue [--cycles 50000] [--baseline-cycles 20]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path


from snapbench.analysis.fatigue import Trapezoid
from snapbench.instruments.config import builtin_sim
from snapbench.instruments.rig import open_rig
from snapbench.records import runfile


def host_timed(cycles: int) -> float:
    """Wall seconds per loading cycle of a host-timed trapezoid (the baseline)."""
    u = Trapezoid().samples(100.0)
    with open_rig(builtin_sim()) as rig:
        rig.sim.set_stopcock("valve")
        t = rig.clock.now()
        w0 = time.perf_counter()
        for _ in range(cycles):
            for kpa in u:
                rig.valve.set_kpa(float(kpa))
                rig.transducer.average(t, t + 0.01, mains_reject=False)
                t += 0.01
        return (time.perf_counter() - w0) / cycles


def campaign(cycles: int, folder: Path) -> dict:
    out = folder / "fat.h5"
    w0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "snapbench.cli", "run", "fatigue", "--rig", "sim",
                        "--cycles", str(cycles), "--out", str(out), "--yes", "--json"],
                       capture_output=True, text=True)
    wall = time.perf_counter() - w0
    if p.returncode != 0:
        raise SystemExit(p.stderr)
    r = runfile.read(out)
    loading = [e for e in r.events if e["kind"] in ("loading", "loaded")]
    spans = [b["t_s"] - a["t_s"] for a, b in zip(loading[::2], loading[1::2])]
    return {"wall_s": wall, "rig_s": float(r.events[-1]["t_s"]), "loading_rig_s": sum(spans),
            "bytes": out.stat().st_size, "cycles": int(r.cycles.size),
            "characterisations": len({int(c) // 5 for c in r.measurement()["cycle"]})}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cycles", type=int, default=50_000)
    ap.add_argument("--baseline-cycles", type=int, default=20)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        c = campaign(args.cycles, Path(d))
    base = host_timed(args.baseline_cycles)
    per = c["wall_s"] / c["cycles"]  # all in: an upper bound on the loading's own cost
    print("| what | cycles | wall s | rig h | rig s per wall s | file MB |")
    print("|---|---|---|---|---|---|")
    print(f"| campaign (DAQ-timed loading + {c['characterisations']} characterisations) | "
          f"{c['cycles']:,} | {c['wall_s']:.1f} | {c['rig_s'] / 3600:.1f} | "
          f"{c['rig_s'] / c['wall_s']:,.0f} | {c['bytes'] / 1e6:.1f} |")
    print(f"| baseline: host-timed loading (setpoint + 10 kHz average per 10 ms) | "
          f"{args.baseline_cycles} | {base * args.baseline_cycles:.1f} | "
          f"{args.baseline_cycles * Trapezoid().period_s / 3600:.2f} | "
          f"{Trapezoid().period_s / base:,.0f} | - |")
    print(f"\nwall per loading cycle: campaign (all in) {per * 1e3:.2f} ms, host-timed "
          f"{base * 1e3:.1f} ms: {base / per:.0f}x")
    print(f"loading alone: {c['loading_rig_s'] / 3600:.1f} h of the campaign's "
          f"{c['rig_s'] / 3600:.1f} h of rig time (the paper: about 139 h of loading)")
    print(f"a full campaign host-timed would take ~{base * c['cycles'] / 60:.0f} min of wall "
          f"time for its loading alone")


if __name__ == "__main__":
    main()
