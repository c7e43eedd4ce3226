"""`snapbench gallery`: the README's still figures, made from the simulated rig."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import click

from .common import BadInput, cli

# (file, what, command): each run on the built-in simulated rig, offscreen
RUNS = [
    ("live-pv.png", "the live window on a PV run (S3.2)",
     ["run", "pv", "--rig", "sim", "--yes", "--live", "--out", "{runs}/pv.h5"]),
    ("live-piano.png", "the live window on the piano (S7.4, S8)",
     ["run", "piano", "--rig", "sim", "--melody", "ode-to-joy", "--yes", "--live",
      "--pv-cycles", "{pv_cycles}", "--out", "{runs}/piano.h5"]),
    (None, "a flow-rate sweep (Fig. S6)",
     ["run", "sweep", "--rig", "sim", "--yes", "--cycles", "{cycles}", "--out",
      "{runs}/sweep.h5"]),
    (None, "an external-load test (Fig. S7)",
     ["run", "load", "--rig", "sim", "--yes", "--cycles", "{cycles}", "--out",
      "{runs}/load.h5"]),
    (None, "a fatigue campaign (Fig. 2B)",
     ["run", "fatigue", "--rig", "sim", "--yes", "--cycles", "{loading}", "--pv-cycles",
      "{pv_cycles}", "--out", "{runs}/fatigue.h5"]),
    ("fig-pv.png", "Fig. 2A(i) of the PV run", ["figure", "{runs}/pv.h5", "--out", "{file}"]),
    ("fig-sweep.png", "Fig. S6 of the sweep", ["figure", "{runs}/sweep.h5", "--out", "{file}"]),
    ("fig-load.png", "Fig. S7 of the load test", ["figure", "{runs}/load.h5", "--out", "{file}"]),
    ("fig-fatigue.png", "Fig. 2B of the campaign",
     ["figure", "{runs}/fatigue.h5", "--out", "{file}"]),
    ("fig-piano.png", "Fig. 4F of the performance",
     ["figure", "{runs}/piano.h5", "--out", "{file}"]),
    ("preisach.png", "Fig. 4D: Ode to Joy's designed thresholds in the Preisach plane",
     ["design", "actuators", "--melody", "ode-to-joy", "--material", "pdms", "--preisach",
      "{file}"]),
]


@cli.command("gallery", short_help="The README's still figures, from the simulated rig.")
@click.option("--out", "folder", required=True, type=click.Path(file_okay=False),
              help="Folder for the PNGs (created); the run files go to its runs/.")
def gallery(folder):
    """Make the README's still figures from the simulated rig, none drawn by hand: the live
    window (`--live`) on a PV run and on the piano, one figure of each kind `snapbench figure`
    draws (PV, sweep, load, fatigue, piano), and the Preisach plane of Ode to Joy's designed
    thresholds (Fig. 4D). Each comes from a run of the built-in simulated rig, in its own
    process, offscreen; the run files stay in FOLDER/runs. About a minute on two cores.

    Exit status: 0 done, 1 a step failed (its message), 2 bad input.
    """
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise BadInput(f"--out {folder}: is a file; give a folder")
    runs = out / "runs"
    try:
        runs.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise BadInput(f"--out {folder}: cannot create it ({e.strerror or e})") from None
    values = {"runs": str(runs), "cycles": "2", "pv_cycles": "2", "loading": "10000"}
    env = {**os.environ, "QT_QPA_PLATFORM": "offscreen"}
    for name, what, args in RUNS:
        target = out / name if name else None
        vals = {**values, "file": str(target)}
        cmd = [sys.executable, "-m", "snapbench.cli",
               *[a.format(**vals) for a in args]]
        if args[0] == "run":
            cmd.append("--overwrite")
        run_env = dict(env)
        if target is not None and "--live" in args:
            run_env["SNAPBENCH_LIVE_SNAPSHOT"] = str(target)
        t0 = time.monotonic()
        p = subprocess.run(cmd, capture_output=True, text=True, env=run_env)
        if p.returncode != 0:
            why = (p.stderr.strip().splitlines() or ["no message"])[-1]
            click.echo(f"gallery: {what} failed: {why}", err=True)
            sys.exit(1)
        if target is not None and not target.exists():
            click.echo(f"gallery: {what}: {target} was not written", err=True)
            sys.exit(1)
        click.echo(f"{(target or runs).as_posix()}: {what} ({time.monotonic() - t0:.0f} s)")
