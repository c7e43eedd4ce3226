"""Whole-chain runs made once per test session and read by every test that needs them.

The README's `./dev demo`, its calibration loop and its piano run are the same commands other
tests check in detail; each is run once, in a folder of its own, whichever test asks first
(under pytest-xdist the workers share the session's temporary folder and take a file lock,
so a second asker waits for the first run instead of starting its own). The folder is
read-only by convention: a test that changes files copies them first."""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-m", "snapbench.cli"]
# the README's first command (its outputs in runs/demo-DATE/), and its calibration loop with
# tests/test_readme.py's SMALL arguments
DEMO = [str(ROOT / "dev"), "demo"]
PAPER_LOOP = [*CLI, "demo", "--world", "paper", "--out", "loop", "--pv-cycles", "2"]


@dataclass(frozen=True)
class SharedRun:
    folder: Path  # the run's working directory: its outputs are named relative to it
    returncode: int
    stdout: str
    stderr: str


def _root(tmp_path_factory) -> Path:
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):  # popen-gwN, below the session's folder
        base = base.parent
    root = base / "shared-runs"
    root.mkdir(exist_ok=True)
    return root


def shared_run(tmp_path_factory, argv: list[str], *, env: dict | None = None,
               timeout: float = 900) -> SharedRun:
    """``argv`` run once per session in its own folder (the same argv and env, the same
    run); its exit status and output."""
    key = hashlib.sha1(json.dumps([argv, sorted((env or {}).items())]).encode()).hexdigest()
    root = _root(tmp_path_factory)
    folder = root / key[:16]
    with open(root / f"{key[:16]}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        done = root / f"{key[:16]}.json"
        if not done.exists():
            folder.mkdir(exist_ok=True)
            # `./dev demo` writes below $SNAPBENCH_RUNS (else the repository's runs/)
            p = subprocess.run(argv, cwd=folder, capture_output=True, text=True,
                               timeout=timeout, env={**os.environ, **(env or {}),
                                                     "SNAPBENCH_RUNS": str(folder / "runs")})
            done.write_text(json.dumps({"returncode": p.returncode, "stdout": p.stdout,
                                        "stderr": p.stderr}))
        r = json.loads(done.read_text())
    return SharedRun(folder, r["returncode"], r["stdout"], r["stderr"])


def demo_of(run: SharedRun) -> tuple[Path, dict]:
    """(the folder, the document) of the one demo a shared run wrote (FOLDER/demo.json)."""
    docs = sorted(run.folder.glob("**/demo.json"))
    top = [d for d in docs if not d.parent.name.startswith("round-")]
    assert len(top) == 1, (docs, run.stderr[-2000:])
    return top[0].parent, json.loads(top[0].read_text())
