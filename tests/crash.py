"""Kill a PV run with SIGKILL at chosen moments, resume it, and judge the record.

Shared by tests/test_resume.py (a few trials) and benchmarks/bench_resume.py (twenty).
A moment is ``("prep", None)``: once the attempt has begun, while it prepares (prompts, draw,
zero) or, when the poll comes late, in its first rows; ``("rows", n)``: once the file holds n sample rows in all and the attempt has
written at least one of them (a target an earlier, late kill has passed falls on this
attempt's first rows), and at least MARGIN_ROWS before the attempt would end.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from snapbench.records import runfile

CLI = [sys.executable, "-m", "snapbench.cli"]
ROWS_PRECONDITION = 8064  # 7 preconditioning cycles of 2 x 576 steps on the default sim
ROWS_TOTAL = ROWS_PRECONDITION + 5 * 768


def _state(out: Path) -> tuple[int, int]:
    """(sample rows, attempts that have started) of the run file as a SWMR reader sees it now,
    (0, 0) while it cannot be opened. Only the row counts are read, so that polling costs the
    run being watched little (runfile.read, which the judging uses, verifies every row)."""
    import h5py

    try:
        with h5py.File(out, "r", swmr=True) as f:  # locks on: any reader
            f["samples"].refresh()
            f["events"].refresh()
            ev = f["events"]
            kinds = ev.fields(["kind", "attempt"])[:]
            started = {int(a) for k, a in zip(kinds["kind"], kinds["attempt"]) if k == b"attempt"}
            return int(f["samples"].shape[0]), len(started)
    except (OSError, KeyError, ValueError, RuntimeError):
        return 0, 0


def _rows_left(out: Path) -> int:
    """Sample rows a resume of ``out`` will write before it ends (from its last seal)."""
    import json

    import h5py

    try:
        with h5py.File(out, "r", swmr=True) as f:  # locks on: any reader
            seals = f["seals"][:]
        state = json.loads(bytes(seals[-1]["state"]).decode()) if seals.size else {}
    except (OSError, KeyError, ValueError, RuntimeError):
        return ROWS_TOTAL
    if state.get("phase") == "measure":
        return (5 - int(state.get("cycle", 0))) * 768
    if state.get("phase") == "precondition":
        return max(2, 7 - int(state.get("cycle", 0))) * 1152 + 5 * 768
    return ROWS_TOTAL


LAST_STDERR = [""]  # what the last attempt that ended by itself printed
MARGIN_ROWS = 400  # a kill aims this far before the attempt's end, so a late poll still lands


def run_until(args: list[str], out: Path, moment, *, timeout_s: float = 300.0):
    """Start the CLI; SIGKILL it at ``moment``. Returns "killed", or its exit status if it
    ended first. Each poll reads the file the way any reader would (SWMR, while written)."""
    rows0, attempts0 = _state(out) if out.exists() else (0, 0)
    kind, n = moment
    if kind == "rows":
        left = _rows_left(out) if out.exists() else ROWS_TOTAL
        n = min(max(n, rows0 + 1), rows0 + max(1, left - MARGIN_ROWS))
    proc = subprocess.Popen(CLI + args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            stdin=subprocess.DEVNULL)
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                LAST_STDERR[0] = proc.stderr.read().decode(errors="replace")
                return proc.returncode
            if out.exists():
                rows, attempts = _state(out)
                # "prep" kills as soon as the attempt has begun: in its preparation, or in its
                # first rows when the poll comes late (preparation takes a fraction of a second
                # of wall time in virtual time)
                hit = attempts > attempts0 if kind == "prep" else rows >= max(n, rows0 + 1)
                if hit:
                    os.kill(proc.pid, signal.SIGKILL)
                    proc.wait(30)
                    return "killed"
            time.sleep(0.02)
        raise TimeoutError(f"{args}: no {moment} within {timeout_s} s")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(30)


def random_moments(rng: random.Random, kills: int = 3) -> list:
    """The first kill in preparation, preconditioning or measurement; the next ones during
    the resumes that follow, each later in the record than the one before."""
    moments = []
    low = 0
    for k in range(kills):
        phase = rng.choice(["prep", "precondition", "measure"])
        if phase == "prep":
            moments.append(("prep", None))
            continue
        lo, hi = ((max(low, 1), ROWS_PRECONDITION) if phase == "precondition"
                  else (max(low, ROWS_PRECONDITION), ROWS_TOTAL - 50))
        if lo >= hi:
            lo, hi = max(low, 1), ROWS_TOTAL - 50
        n = rng.randrange(lo, max(lo + 1, hi))
        moments.append(("rows", n))
        low = n + 1
    return moments


def trial(folder: Path, moments: list, *, name: str = "run.h5") -> dict:
    """Kill a run at each moment in turn (the first run, then each resume), resume it to the
    end, and describe the record: what the acceptance of issue #6 asks of it."""
    out = folder / name
    outcomes = []
    seen_rows: list[np.ndarray] = []
    args = ["run", "pv", "--out", str(out), "--yes"]
    for moment in moments:
        outcomes.append(run_until(args, out, moment))
        if out.exists():
            try:
                seen_rows.append(runfile.read(out).samples["t_s"].copy())
            except runfile.RunFileError:
                pass
        args = ["run", "pv", "--resume", str(out), "--yes"]
    p = subprocess.run(CLI + args, capture_output=True, text=True, timeout=600,
                       stdin=subprocess.DEVNULL)
    run = runfile.read(out)
    m = run.measurement()
    kept = run.samples["t_s"]
    # every row an earlier attempt had written is still there, in place
    lost = sum(int(not np.array_equal(kept[:r.size], r)) for r in seen_rows)
    strokes = list(zip(m["cycle"].tolist(), m["stroke"].tolist()))
    per_stroke = {s: strokes.count(s) for s in set(strokes)}
    return {
        "moments": moments, "outcomes": outcomes, "exit": p.returncode, "stderr": p.stderr,
        "status": run.status, "attempts": run.attempts,
        "attempt_events": sum(e["kind"] == "attempt" for e in run.events),
        "cycles": sorted(set(m["cycle"].tolist())),
        "monotonic": bool(np.all(np.diff(kept) > 0)),
        "rows_per_stroke": sorted(set(per_stroke.values())),
        "strokes": len(per_stroke),
        "superseded": int(run.samples["superseded"].sum()),
        "earlier_rows_lost": lost,
        "analysis": run.analysis,
    }
