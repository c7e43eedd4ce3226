"""Run files every HDF5 reader opens: the system's HDF5 1.10 tools (Debian's hdf5-tools) dump
finished, crashed, resumed and salvaged run files whole, and a plain C SWMR reader on the
system's libhdf5 follows a run while it is written. Files an earlier snapbench wrote in the
newest format of its HDF5 stay readable and resumable, and `snapbench runs rewrite` makes
them readable by the old tools too."""

from __future__ import annotations

import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import crash
from snapbench.records import runfile

CLI = [sys.executable, "-m", "snapbench.cli"]
REPO = Path(__file__).resolve().parent.parent
FOLLOWER = Path(__file__).resolve().parent / "hil" / "swmr_follow.c"
TOOLS = shutil.which("h5dump") and shutil.which("h5ls")
needs_tools = pytest.mark.skipif(not TOOLS, reason="HDF5 1.10 tools: apt-get install hdf5-tools")
# what an earlier snapbench did: the newest encodings of whichever HDF5 h5py bundles
OLD_WRITER = ("import sys, snapbench.records.runfile as rf; rf.LIBVER = 'latest'; "
              "from snapbench.cli import main; main(sys.argv[1:])")


def cli(*args, timeout=600):
    return subprocess.run(CLI + list(args), capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


def kill_at_rows(cmd: list[str], out: Path, rows: int) -> None:
    """Start ``cmd`` and SIGKILL it once ``out`` holds ``rows`` sample rows."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while proc.poll() is None and time.monotonic() < deadline:
        if out.exists() and crash._state(out)[0] >= rows:
            proc.send_signal(signal.SIGKILL)
            break
        time.sleep(0.002)
    proc.wait(30)
    assert proc.returncode == -signal.SIGKILL, "the run ended before the kill"


def h5_rows(path: Path) -> dict[str, int]:
    """Row counts of the run file's datasets, as the system's h5ls lists them."""
    p = subprocess.run(["h5ls", "-r", str(path)], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stdout + p.stderr
    return {m.group(1): int(m.group(2))
            for m in re.finditer(r"^/(\w+)\s+Dataset \{(\d+)/Inf\}", p.stdout, re.M)}


def dumps_whole(path: Path) -> None:
    """h5dump reads every attribute, dataset and row of ``path``; its row counts are the
    suite's."""
    for args in (["-H"], []):
        p = subprocess.run(["h5dump", *args, str(path)], capture_output=True, text=True,
                           timeout=120)
        assert p.returncode == 0 and "h5dump error" not in p.stderr, (path, p.stderr[:400])
    run = runfile.read(path)
    assert h5_rows(path) == {"samples": run.raw_samples.size, "events": run.raw_events.size,
                             "cycles": run.raw_cycles.size, "seals": run.trust["seals_in_file"]}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A finished run; a run killed in its measurement and resumed (its crash image kept);
    a copy of that crash image cut short, as a power cut leaves it, and salvaged."""
    d = tmp_path_factory.mktemp("h5")
    finished = d / "finished.h5"
    assert cli("run", "pv", "--out", str(finished), "--yes", "--cycles", "2").returncode == 0
    resumed = d / "resumed.h5"
    kill_at_rows(CLI + ["run", "pv", "--out", str(resumed), "--yes", "--cycles", "3"], resumed,
                 crash.ROWS_PRECONDITION + 1000)
    salvaged = d / "salvaged.h5"
    with open(resumed, "rb") as a, open(salvaged, "wb") as b:
        b.write(a.read(int(resumed.stat().st_size * 0.8)))
    p = cli("run", "pv", "--resume", str(resumed), "--yes")
    assert p.returncode == 0, p.stderr
    runfile.recover(salvaged)
    return {"finished": finished, "crashed": d / "resumed.crashed.h5", "resumed": resumed,
            "salvaged": salvaged}


@needs_tools
@pytest.mark.parametrize("kind", ["finished", "crashed", "resumed", "salvaged"])
def test_the_systems_hdf5_tools_dump_every_kind_of_run_file(files, kind):
    path = files[kind]
    status = {"finished": "complete", "crashed": "running", "resumed": "resumed",
              "salvaged": "crashed"}[kind]
    assert runfile.read(path).status == status
    dumps_whole(path)


def _follower() -> Path:
    out = REPO / "build" / "hil" / "swmr_follow"
    if not out.exists() or out.stat().st_mtime < FOLLOWER.stat().st_mtime:
        out.parent.mkdir(parents=True, exist_ok=True)
        p = subprocess.run(["gcc", "-O2", "-o", str(out) + ".part", str(FOLLOWER),
                            "-I/usr/include/hdf5/serial", "-L/usr/lib/x86_64-linux-gnu/hdf5/serial",
                            "-lhdf5"], capture_output=True, text=True)
        if p.returncode:
            pytest.skip("a C SWMR reader on HDF5 1.10: apt-get install libhdf5-dev "
                        f"({p.stderr.strip().splitlines()[-1] if p.stderr.strip() else ''})")
        Path(str(out) + ".part").replace(out)
    return out


@pytest.mark.skipif(not Path("/usr/include/hdf5/serial/hdf5.h").exists(),
                    reason="a C SWMR reader on HDF5 1.10: apt-get install libhdf5-dev")
def test_a_swmr_reader_on_hdf5_1_10_follows_a_run_being_written(tmp_path):
    """The C reader opens the file as a SWMR reader while the run writes it and sees it grow,
    its clock rising, to the last row; then the status the run closed it with."""
    out = tmp_path / "live.h5"
    follow = subprocess.Popen([str(_follower()), str(out), "120"], stdout=subprocess.PIPE,
                              text=True)
    p = cli("run", "pv", "--out", str(out), "--yes", "--cycles", "2")
    assert p.returncode == 0, p.stderr
    lines = follow.communicate(timeout=60)[0].splitlines()
    rows = [int(line.split()[1]) for line in lines if line.startswith("rows ")]
    assert all(line.endswith(" ok") for line in lines if line.startswith("rows "))
    assert len(rows) >= 3 and rows == sorted(set(rows))  # it grew, seen in several steps
    assert rows[-1] == runfile.read(out).raw_samples.size
    assert lines[-1] == "status complete"


@needs_tools
def test_files_in_the_newest_format_stay_readable_resumable_and_can_be_rewritten(tmp_path):
    """A run an earlier snapbench wrote with libver "latest" (HDF5 2.0's datatype encodings
    under today's h5py) and killed: this snapbench reads and resumes it; the resume rewrites
    it for HDF5 1.10; `runs rewrite` does the same to a finished one, keeping the original,
    every row and the seals."""
    old = [sys.executable, "-c", OLD_WRITER]
    killed = tmp_path / "killed.h5"
    kill_at_rows(old + ["run", "pv", "--out", str(killed), "--yes", "--cycles", "2"], killed,
                 crash.ROWS_PRECONDITION + 500)
    assert runfile.read(killed).status == "running"
    p = cli("run", "pv", "--resume", str(killed), "--yes")
    assert p.returncode == 0, p.stderr
    dumps_whole(killed)
    finished = tmp_path / "old.h5"
    assert subprocess.run(old + ["run", "pv", "--out", str(finished), "--yes", "--cycles", "1"],
                          capture_output=True).returncode == 0
    before = runfile.read(finished)
    assert subprocess.run(["h5dump", "-H", str(finished)], capture_output=True).returncode != 0
    p = cli("runs", "rewrite", str(finished))
    assert p.returncode == 0 and "old.orig.h5" in p.stdout, p.stderr
    dumps_whole(finished)
    after = runfile.read(finished)
    assert after.raw_samples.tobytes() == before.raw_samples.tobytes()
    assert after.trust == before.trust and after.analysis == before.analysis
    assert (tmp_path / "old.orig.h5").read_bytes() != finished.read_bytes()
    p = cli("runs", "rewrite", str(tmp_path / "nope.h5"))
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1
