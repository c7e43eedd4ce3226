"""The library (snapbench/api.py, docs/python.md): the bench as a context manager, runs with
a handle (pause, resume, stop), a notebook's interrupt, arrays and figures into axes, lazy
imports."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import snapbench as sb

ROOT = Path(__file__).resolve().parents[1]


def _py(code: str, cwd, timeout=300, **kw):
    return subprocess.Popen([sys.executable, "-c", textwrap.dedent(code)], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def test_import_snapbench_loads_neither_qt_nor_numba():
    """`import snapbench` and its public names stay light: Qt and numba come with the live
    window and the analysis, not with the import."""
    code = """
        import sys, snapbench
        for name in snapbench.__all__:
            getattr(snapbench, name)
        heavy = {'PyQt6', 'numba', 'pyqtgraph', 'felupe', 'sklearn', 'matplotlib'}
        print(sorted({m.split('.')[0] for m in sys.modules} & heavy))
    """
    p = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "[]"


def test_a_pv_run_reads_back_as_arrays_and_plots_into_given_axes(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = tmp_path / "d5.h5"
    with sb.Bench("sim", sim_actuator="pmax=13.3kPa pmin=4.3kPa", operator="ada") as bench:
        res = bench.run("pv", out, cycles=2, actuator="id=D5 theta=46 ts=1.44mm ro=10mm")
    assert res.status == "complete"
    assert res.analysis["p_max_kpa"] == pytest.approx(13.3, abs=0.15)
    assert res.analysis["p_min_kpa"] == pytest.approx(4.3, abs=0.15)
    run = sb.read_run(out)
    m = run.measurement()
    assert set(m["cycle"]) == {0, 1} and np.all(np.diff(m["t_s"]) > 0)
    assert sb.analyze(out)["p_max_kpa"] == pytest.approx(res.analysis["p_max_kpa"])
    fig, (a, b) = plt.subplots(1, 2)
    assert sb.plot(run, a) is fig
    assert len(a.lines) >= 4 and not b.lines  # drawn where asked, nowhere else
    with pytest.raises(ValueError, match="1 panel"):
        sb.plot(run, [a, b])
    plt.close(fig)


def test_bad_input_is_the_named_error_before_anything_moves(tmp_path):
    with sb.Bench("sim") as bench:
        with pytest.raises(sb.InputError, match="no parameter 'cycels'"):
            bench.run("pv", tmp_path / "a.h5", cycels=3)
        with pytest.raises(sb.InputError, match="unknown protocol"):
            bench.run("pvv", tmp_path / "a.h5")
        with pytest.raises(sb.InputError, match="cycles"):
            bench.run("pv", tmp_path / "a.h5", cycles=0)
        with pytest.raises(sb.InputError, match="theta"):
            bench.run("pv", tmp_path / "a.h5", actuator="theta=abc")
    assert not (tmp_path / "a.h5").exists()
    with pytest.raises(sb.RunFileError):
        sb.read_run(tmp_path / "missing.h5")


def test_pause_resume_and_stop_are_methods_of_the_running_handle(tmp_path):
    """Deterministic whatever the machine's speed: a pause lands at the next checkpoint,
    which every run has (one per cycle, preconditioning included)."""
    with sb.Bench("sim") as bench:
        h = bench.start("pv", tmp_path / "h.h5", cycles=2)
        assert h.pause(timeout=120) and h.state == "paused"
        size = (tmp_path / "h.h5").stat().st_size
        time.sleep(1.0)
        assert h.running and (tmp_path / "h.h5").stat().st_size == size  # paused: no rows
        h.resume()
        res = h.wait(timeout=300)
    assert res.status == "complete" and h.state == "ended"
    kinds = _kinds(tmp_path / "h.h5")
    assert kinds.count("pause") == 1 and kinds.count("resume") == 1
    with sb.Bench("sim") as bench:
        h = bench.start("pv", tmp_path / "s.h5", cycles=3)
        assert h.pause(timeout=120)
        h.stop()
        assert h.wait(timeout=120).status == "aborted"
        assert sb.read_run(tmp_path / "s.h5").status == "aborted"
        res = bench.run("pv", tmp_path / "s.h5", resume=True, cycles=3)
    assert res.status == "resumed" and len(res.analysis["cycles"]) == 3


def _kinds(path) -> list[str]:
    try:
        return [e["kind"] for e in sb.read_run(path).events]
    except sb.RunFileError:
        return []


def test_a_notebook_interrupt_stops_the_run_safely_at_once_and_it_resumes(tmp_path):
    """SIGINT (the notebook's interrupt button) during `bench.run`: KeyboardInterrupt
    after the rig is safe, the file aborted, readable and resumable to a full run. The run
    is 30 cycles long (many seconds however fast the machine), the interrupt comes in its
    preparation."""
    p = _py(f"""
        import snapbench as sb
        with sb.Bench("sim") as bench:
            try:
                bench.run("pv", {str(tmp_path / 'k.h5')!r}, cycles=30)
            except KeyboardInterrupt:
                print("interrupted")
    """, tmp_path)
    deadline = time.time() + 120
    while time.time() < deadline and len(_kinds(tmp_path / "k.h5")) < 12:
        time.sleep(0.05)
    t0 = time.time()
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0 and out.strip() == "interrupted", err
    assert time.time() - t0 < 20  # at once: not at the end of the run
    run = sb.read_run(tmp_path / "k.h5")
    assert run.status == "aborted" and "safe" in [e["kind"] for e in run.events]
    with sb.Bench("sim") as bench:
        res = bench.run("pv", tmp_path / "k.h5", resume=True, cycles=30)
    assert res.status == "resumed" and len(res.analysis["cycles"]) == 30


def test_design_tools_from_python():
    q = sb.query(46, 0.144)
    assert q["calibrated"] is False and q["p_max_over_g_sd"] == 0
    assert 0.04 < q["p_max_over_g"] < 0.06
    with pytest.raises(sb.InputError, match="outside"):
        sb.query(5, 0.5)
    res = sb.design_sequence("B4 B4 C5 D5 D5 C5 B4 A4 G4 G4 A4 B4 B4 A4 A4")
    assert res.feasible and res.solutions
    assert {"pv", "sweep", "load", "fatigue", "piano"} <= set(sb.list_protocols())


def _blocks(md: Path) -> list[str]:
    text = md.read_text()
    parts = text.split("```python\n")[1:]
    return [p.split("```", 1)[0] for p in parts]


EXAMPLES = [("docs/python.md", k) for k in range(len(_blocks(ROOT / "docs" / "python.md")))]
EXAMPLES += [("README.md", k) for k in range(len(_blocks(ROOT / "README.md")))]


@pytest.mark.parametrize("doc,k", EXAMPLES)
def test_the_python_examples_of_the_docs_run(tmp_path, doc, k):
    code = _blocks(ROOT / doc)[k]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300, env=env)
    assert p.returncode == 0, p.stderr[-2000:]
    if k == 0:
        assert (tmp_path / "d5.png").stat().st_size > 10_000
        assert len(code.strip().splitlines()) < 30  # a notebook's cell, not a program
    if doc.startswith("docs") and k == 1:
        assert p.stdout.split() == ["paused", "aborted", "resumed", "3"]
    if doc.startswith("docs") and "ClosedLoop" in code:  # every step said its result
        lines = p.stdout.splitlines()
        assert lines[0] == str(["D4", "G4", "A4", "B4", "C5", "D5"]) and "True" in lines
        assert (tmp_path / "loop" / "report.html").stat().st_size > 100_000


def test_a_run_file_becomes_a_dataframe(tmp_path):
    pd = pytest.importorskip("pandas")
    out = tmp_path / "df.h5"
    with sb.Bench("sim") as bench:
        bench.run("pv", out, cycles=1)
    run = sb.read_run(out)
    df = run.to_dataframe(measurement_only=True)
    assert isinstance(df, pd.DataFrame)
    assert len(df) == len(run.measurement()["p_kpa"])
    assert np.array_equal(df["p_kpa"].to_numpy(), run.measurement()["p_kpa"])


def test_mypy_checks_the_public_module():
    """The public module's type hints hold (mypy, the test extra; CI runs this test)."""
    p = subprocess.run([sys.executable, "-m", "mypy", "--ignore-missing-imports",
                        "--follow-imports=silent", "--no-error-summary",
                        "snapbench/api.py", "snapbench/loop.py", "snapbench/__init__.py"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
