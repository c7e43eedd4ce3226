"""PV characterisation end to end: run files, recovery after SIGKILL, concurrent reading."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import crash
import pytest

from snapbench.instruments.config import builtin_sim
from snapbench.mocks.physics import ActuatorModel, synthetic_curve
from snapbench.records import runfile
from snapbench.protocols.engine import Answers
from snapbench.protocols.pv import PVParams
from snapbench.protocols.runner import run_pv

CLI = [sys.executable, "-m", "snapbench.cli"]


def test_pv_run_recovers_the_simulated_thresholds(tmp_path):
    """Paper noise (15.2 Pa counts, 50 Hz pickup, drift), 5 cycles: p_max within 0.3 %, p_min
    within 1 %, isochoric volumes within 2 % of the actuator's true values."""
    curve = synthetic_curve(13.29, 4.28, v_up=520.0, v_down=300.0)
    act = ActuatorModel(curve)
    scales = []

    def truth(ev):
        if ev["type"] == "stroke_start" and ev["phase"] == 0 and ev["volume_ul"] > 0:
            scales.append(act.scale())  # Mullins residue at this cycle

    out = run_pv(tmp_path / "run.h5", builtin_sim(), PVParams(), answers=Answers(yes=True),
                 sim_options={"actuator": act}, progress=False, sinks=[truth])
    assert out.status == "complete"
    r = out.analysis
    s = float(np.mean(scales))
    assert r["p_max_kpa"] == pytest.approx(13.29 * s, rel=0.003)
    assert r["p_min_kpa"] == pytest.approx(curve.p_min * s, rel=0.01)
    assert r["isochoric"]["v_inflation_ul"] == pytest.approx(520.0, rel=0.02)
    assert r["isochoric"]["v_deflation_ul"] == pytest.approx(300.0, rel=0.02)
    assert len(r["cycles"]) == 5
    assert r["p_max_std_kpa"] < 0.05


def test_answer_file_is_checked_before_the_run(tmp_path):
    """Wrong keys or values in --answers: one line, exit 2, and no run file that blocks the
    name afterwards."""
    for text, needle in (("assembel = true\n", "unknown prompt 'assembel'"),
                         ("assemble = 'yes'\n", "answer true"),
                         ("\xff\xfe", "not UTF-8")):
        ans = tmp_path / "a.toml"
        ans.write_bytes(text.encode("latin-1"))
        out = tmp_path / "r.h5"
        p = subprocess.run(CLI + ["run", "pv", "--out", str(out), "--answers", str(ans)],
                           capture_output=True, text=True, timeout=120)
        assert p.returncode == 2 and needle in p.stderr, p.stderr
        assert len(p.stderr.strip().splitlines()) == 1 and not out.exists()


def test_run_file_schema_and_events(tmp_path):
    out = run_pv(tmp_path / "run.h5", builtin_sim(), PVParams(cycles=2, volume_ul=600.0),
                 answers=Answers(yes=True), notes="bench test", progress=False)
    run = runfile.read(out.path)
    assert run.status == "complete" and run.end_time
    a = run.attrs
    assert a["format"] == "snapbench-run" and a["protocol"] == "pv" and a["notes"] == "bench test"
    assert json.loads(a["parameters"])["cycles"] == 2
    assert json.loads(a["rig"])["pump"]["ul_per_step"] == pytest.approx(2.0833, abs=1e-4)
    assert "transducer_gain_kpa_per_v" in json.loads(a["calibration"])
    m = run.measurement()
    steps = int(round(600 / 2.08333))
    assert m["t_s"].size == 2 * 2 * steps
    assert set(np.unique(m["cycle"])) == {0, 1}
    assert np.all(np.diff(run.samples["t_s"]) > 0)
    kinds = [e["kind"] for e in run.events]
    syncs = [e for e in run.events if e["kind"] == "sync"]
    assert len(syncs) == 2 * 2 * 2  # start and end of every measured stroke
    assert "prompt" in kinds and "answer" in kinds and "checkpoint" in kinds and "zero" in kinds
    assert run.checkpoint == {"phase": "measure", "cycle": 2}
    # every checkpoint sealed the file: the last seal covers every row and every event
    assert run.trust["seals"] == run.trust["seals_in_file"] == kinds.count("checkpoint")
    assert run.trust["sealed_samples"] == run.samples["t_s"].size
    assert kinds[run.trust["sealed_events"]:] == ["safe"]  # written after the last seal
    assert run.events[-1]["data"] == {"pump": "stopped", "valve_kpa": 0.0}
    assert set(np.unique(run.samples["attempt"])) == {0} and run.samples["superseded"].sum() == 0
    # the balance of every cycle was checked and found tight (no leak on the default sim)
    lost = [e["data"]["lost_ul"] for e in run.events if e["kind"] == "balance"]
    # (each cycle against the one before it: all but the first of preconditioning and of
    # measurement)
    assert len(lost) == kinds.count("checkpoint") - 2 and max(abs(x) for x in lost) < 1.0
    assert run.analysis["p_max_kpa"] > 13 and len(run.analysis["curve"]["loading"]["p_kpa"]) == steps


def test_prompt_without_answer_fails_before_the_run(tmp_path):
    """Nobody at the keyboard and no answers: refused before anything is written."""
    p = subprocess.run(CLI + ["run", "pv", "--out", str(tmp_path / "r.h5")], capture_output=True,
                       text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert p.returncode == 2 and "prompt 'assemble'" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "r.h5").exists()


def test_answer_file_drives_prompts(tmp_path):
    ans = tmp_path / "answers.toml"
    ans.write_text("assemble = true\ndegas = true\nreservoir = true\n\"close-reservoir\" = true\n")
    out = tmp_path / "r.h5"
    p = subprocess.run(CLI + ["run", "pv", "--out", str(out), "--answers", str(ans), "--cycles",
                              "1", "--volume", "600"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "p_max" in p.stdout and f"snapbench analyze {out}" in p.stdout


def test_resume_of_a_finished_run_says_so_and_runs_nothing(tmp_path):
    out = run_pv(tmp_path / "r.h5", builtin_sim(), PVParams(cycles=1, volume_ul=600.0),
                 answers=Answers(yes=True), progress=False)
    before = runfile.read(out.path)
    p = subprocess.run(CLI + ["run", "pv", "--resume", str(out.path), "--yes"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and "finished (complete); nothing to resume" in p.stderr
    after = runfile.read(out.path)
    assert after.samples["t_s"].size == before.samples["t_s"].size  # no prompt, draw or zero
    assert len(after.events) == len(before.events) and after.attempts == 1


@pytest.mark.parametrize("args,needle", [
    (["--sim-actuator", "pmax=13.29kPa"], "needs at least pmax= and pmin="),
    (["--sim-actuator", "pmax=1kPa pmin=4kPa"], "must be greater"),
    (["--sim-actuator", "pmax=13psi pmin=4kPa"], "bad unit"),
    (["--rate", "500"], "rate_ul_s"),
])
def test_bad_run_inputs_exit_2(tmp_path, args, needle):
    p = subprocess.run(CLI + ["run", "pv", "--out", str(tmp_path / "r.h5"), "--yes", *args],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and needle in p.stderr and "Traceback" not in p.stderr


SLOW = ["--rate", "16", "--cycles", "8"]  # about 4x the wall time of a default cycle


def _measured_rows(out) -> int:
    """Measurement rows so far, from the row count a SWMR reader sees (cheap enough to poll
    every few ms: a whole simulated run takes seconds here)."""
    return max(0, crash._state(out)[0] - crash.ROWS_PRECONDITION)


def _run_until_measuring(out):
    proc = subprocess.Popen(CLI + ["run", "pv", "--out", str(out), "--yes", *SLOW],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if out.exists() and _measured_rows(out) > 100:
            return proc
        time.sleep(0.005)
    proc.kill()
    pytest.fail("the run did not reach its measurement")


def test_first_ctrl_c_pauses_at_the_next_checkpoint(tmp_path):
    out = tmp_path / "run.h5"
    proc = _run_until_measuring(out)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1 and "paused" in err and "Traceback" not in err
    run = runfile.read(out)
    assert run.status == "aborted"
    kinds = [e["kind"] for e in run.events]
    assert "pause" in kinds
    # it stopped at a checkpoint: a whole number of measured cycles
    assert run.measurement()["t_s"].size % 768 == 0


def test_second_ctrl_c_aborts_safely(tmp_path):
    import select

    out = tmp_path / "run.h5"
    proc = _run_until_measuring(out)
    # send both interrupts well inside one cycle, so the first cannot reach its checkpoint
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if 50 < _measured_rows(out) % 768 < 300:
            break
        time.sleep(0.002)
    proc.send_signal(signal.SIGINT)
    # the second goes as soon as the run says it handled the first (reading stderr, not the
    # run file, whose polling can lag by seconds on a loaded machine)
    seen = b""
    fd = proc.stderr.fileno()
    while b"pausing at the next checkpoint" not in seen:
        assert proc.poll() is None and time.monotonic() < deadline, "run ended early"
        if select.select([fd], [], [], 0.1)[0]:
            seen += os.read(fd, 65536)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    err = seen.decode(errors="replace") + err
    assert proc.returncode == 1 and "aborted by the operator" in err and "Traceback" not in err
    run = runfile.read(out)
    assert run.status == "aborted" and run.samples["t_s"].size > 100
