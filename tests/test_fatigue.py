"""Fatigue campaign (S3.4, Fig. 2B) end to end on the simulated rig, through the CLI.

The simulated actuator's pressures scale by (1 + drift x cycles) (every snap counts, the
loading's and the PV cycles') and by (1 - visco / p_max) for the viscoelastic shift, which
grows over loading cycles toward ``visco`` (63 % in 300) and recovers at rest with a 600 s time
constant. The truth of each characterisation is that model, evaluated at the cycles and rest
the run file records; the analysis must find it within the tolerances stated per test.
"""

from __future__ import annotations

import json
import math
import os
import random
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from snapbench.records import runfile

CLI = [sys.executable, "-m", "snapbench.cli"]
DRIFT = -2e-5
SPEC = f"pmax=13.29kPa pmin=4.28kPa visco=0.5kPa drift={DRIFT}"
PV_S = 2 * 800 / 50  # one PV cycle at the defaults, s


def said(stderr: str) -> list[str]:
    """stderr's lines after the one that marks the simulated rig's instruments SIM."""
    lines = [x for x in stderr.splitlines() if x.strip()]
    assert lines and lines[0].startswith("SIM  "), stderr
    return lines[1:]


def run(*args, timeout=600):
    return subprocess.run(CLI + list(args), capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


def campaign(tmp_path, name, *extra, spec=SPEC):
    out = tmp_path / f"{name}.h5"
    p = run("run", "fatigue", "--rig", "sim", "--out", str(out), "--yes", "--json",
            "--sim-actuator", spec, *extra)
    assert p.returncode == 0, p.stderr
    return out, json.loads(p.stdout)


def preconditioning_cycles(run_file) -> int:
    return next(e["data"]["cycles"] for e in run_file.events
                if e["kind"] == "precondition" and "cycles" in e["data"])


def drift_ratio(run_file, res) -> np.ndarray:
    """(1 + drift x snaps) at the middle of each characterisation, over that at N = 0."""
    k = preconditioning_cycles(run_file)
    snaps = np.array([c["cycle"] + k + 5 * i + 2 for i, c in enumerate(res["characterisations"])])
    return (1 + DRIFT * snaps) / (1 + DRIFT * snaps[0])


@pytest.fixture(scope="module")
def long_rest(tmp_path_factory):
    """2,000 cycles, the default schedule (0, 1, 10, 100, 1000, 2000) and one-hour rests."""
    return campaign(tmp_path_factory.mktemp("fatigue"), "rest", "--cycles", "2000")


def test_the_campaign_recovers_the_configured_drift(long_rest):
    out, res = long_rest
    r = runfile.read(out)
    assert res["cycles_completed"] == res["cycles_planned"] == 2000 and res["stopped"] is None
    chars = res["characterisations"]
    assert [c["cycle"] for c in chars] == [0, 1, 10, 100, 1000, 2000]
    ratio = drift_ratio(r, res)
    for q in ("p_max", "p_min"):
        y = np.array([c[f"{q}_kpa"] for c in chars])
        truth = y[0] * ratio
        # 0.01 kPa: three times the largest spread of a threshold over a characterisation's
        # five cycles (0.003 kPa); the shift left after an hour's rest is 0.001 kPa
        assert np.max(np.abs(y - truth)) < 0.01, (q, y - truth)
        se = [c[f"{q}_std_kpa"] / math.sqrt(5) for c in chars]
        # the truth's slope by numpy's weighted least squares, not the fit under test
        b_true = np.polyfit([c["cycle"] for c in chars], truth, 1, w=1 / np.asarray(se))[0]
        b, sb = res[f"slope_{q}_kpa_per_cycle"]
        assert abs(b - b_true) <= 3 * sb, (q, b, sb, b_true)  # 3 of its own standard errors
    assert res["n0"]["p_max_kpa"] == chars[0]["p_max_kpa"]
    lo = res["loading"]
    assert lo["cycles_logged"] == 2000 and lo["missed_plateau"] == 0
    # the trapezoid through the valve's 50 ms lag: 10-90 % of a 1 s ramp is 0.8 s
    assert lo["rise_s"]["mean"] == pytest.approx(0.8, abs=0.02)
    assert lo["fall_s"]["mean"] == pytest.approx(0.8, abs=0.02)
    assert lo["high_kpa"]["mean"] - lo["low_kpa"]["mean"] == pytest.approx(30.0, abs=0.1)


def test_the_run_file_holds_every_cycle_once_and_a_small_trace(long_rest):
    out, res = long_rest
    r = runfile.read(out)
    assert r.attrs["protocol"] == "fatigue" and r.format_version == 3 and not r.damage
    c = r.cycles
    assert np.array_equal(c["cycle"], np.arange(2000))
    assert np.all(np.diff(c["t_s"]) > 0) and np.all(c["reached"] == 1)
    trace = r.samples["phase"] == 2
    # the stream of every 1000th cycle: cycles 0 and 1000, 10 s of mains-period means each
    assert sorted(set(r.samples["cycle"][trace].tolist())) == [0, 1000]
    assert trace.sum() == 2 * 500
    again = run("analyze", str(out), "--json")
    assert again.returncode == 0 and json.loads(again.stdout) == res
    fig = out.with_suffix(".png")
    p = run("figure", str(out), "--out", str(fig))
    assert p.returncode == 0 and fig.stat().st_size > 10_000


def test_without_the_recovery_wait_the_viscoelastic_shift_shows(tmp_path):
    out0, res0 = campaign(tmp_path, "norest", "--cycles", "1000", "--schedule", "1000",
                          "--recovery", "0")
    r0 = runfile.read(out0)
    chars = res0["characterisations"]
    assert [c["cycle"] for c in chars] == [0, 1000]
    ratio = drift_ratio(r0, res0)[1]
    # the shift after 1000 cycles from rest: 0.5 (1 - e^(-1000/300)) kPa at p_max, recovering
    # over the characterisation (zero 1 s, each p_max some 7 s into its cycle): the mean of
    # e^(-t/600) over the five cycles' p_max. 10 %: the recovery across the five cycles is
    # itself +-10 % about that mean
    t = 1.0 + 7.0 + PV_S * np.arange(5)
    shift = 0.5 * (1 - math.exp(-1000 / 300)) * float(np.mean(np.exp(-t / 600)))
    for q, scale in (("p_max", 1.0), ("p_min", 4.28 / 13.29)):
        expected = chars[0][f"{q}_kpa"] * ratio - chars[1][f"{q}_kpa"]
        assert expected == pytest.approx(shift * scale, rel=0.10), q
    # after an hour's rest the same loading leaves none: the first test holds its N = 1000
    # point to the drift alone within 0.01 kPa


def test_a_burst_stops_the_campaign_with_the_reason(tmp_path):
    out = tmp_path / "burst.h5"
    p = run("run", "fatigue", "--rig", "sim", "--cycles", "300", "--out", str(out), "--yes",
            "--volume", "600", "--sim-actuator", "pmax=13.29kPa pmin=4.28kPa",
            "--sim-fault", "burst=25kPa")  # PV strokes of 900 µL stay below 21 kPa
    assert p.returncode == 1, p.stderr
    assert "missed its plateaus" in p.stderr and "burst" in p.stderr
    assert "rig left safe" in p.stderr and len(said(p.stderr)) == 1
    a = run("analyze", str(out), "--json")
    res = json.loads(a.stdout)
    assert res["cycles_completed"] < 300 and "missed its plateaus" in res["stopped"]
    r = runfile.read(out)
    assert r.cycles["reached"][-1] == 0 and np.all(r.cycles["reached"][:-1] == 1)
    # the failing cycle's stream is kept for the post-mortem
    assert r.cycles["cycle"][-1] in set(r.samples["cycle"][r.samples["phase"] == 2].tolist())


def test_a_valve_stuck_open_is_an_overpressure(tmp_path):
    out = tmp_path / "stuck.h5"
    # the loading runs from 538 s (after preconditioning and the N = 0 characterisation)
    p = run("run", "fatigue", "--rig", "sim", "--cycles", "600", "--schedule", "300", "--out",
            str(out), "--yes", "--sim-fault", "valve-stuck=70kPa@1000s")
    assert p.returncode == 1, p.stderr
    assert "overpressure in loading cycle" in p.stderr
    assert "shut the compressed-air supply by hand" in p.stderr


@pytest.mark.parametrize("args, needle", [
    (["--cycles", "0"], "--cycles"),
    (["--schedule", "10,x"], "--schedule"),
    (["--schedule", "2.5"], "whole numbers"),
    (["--recovery", "a week"], "--recovery"),
    (["--high", "70"], "valve.max_kpa"),
    (["--high", "30", "--low", "30"], "low < high"),
    (["--flank", "0.0155"], "whole number of samples"),  # 8.031 s at the valve's 100 Hz
])
def test_bad_campaigns_are_one_line_and_exit_2(tmp_path, args, needle):
    p = run("run", "fatigue", "--rig", "sim", "--out", str(tmp_path / "x.h5"), "--yes", *args)
    assert p.returncode == 2, p.stderr
    assert needle in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "x.h5").exists()


def test_resume_refuses_a_run_of_another_kind(tmp_path):
    out = tmp_path / "pv.h5"
    assert run("run", "pv", "--rig", "sim", "--cycles", "1", "--out", str(out),
               "--yes").returncode == 0
    p = run("run", "fatigue", "--resume", str(out), "--yes")
    assert p.returncode == 2 and "'pv' run file" in p.stderr and "Traceback" not in p.stderr


# --- crash and resume ---------------------------------------------------------------------

# one checkpoint per loading stage: a kill in a stage finds cycles logged after its last seal
# (the writer flushes every 50 ms), which a resume must keep. The simulated loading runs
# ~20,000 cycles per CPU second, so a stage is long enough for the kill to find it
STAGE = 3000
KILL_CAMPAIGN = ["--cycles", str(2 * STAGE), "--schedule", str(STAGE), "--recovery", "2h",
                 "--checkpoint-cycles", str(STAGE)]


def _where(out) -> tuple[dict, int, int]:
    """(the last seal's state, cycle rows, attempts begun) as a SWMR reader sees the file."""
    try:
        with h5py.File(out, "r", swmr=True) as f:
            for name in ("seals", "cycles", "events"):
                f[name].refresh()
            seals = f["seals"][:]
            state = json.loads(bytes(seals[-1]["state"]).decode()) if seals.size else {}
            attempts = int(np.count_nonzero(f["events"].fields("kind")[:] == b"attempt"))
            return state, int(f["cycles"].shape[0]), attempts
    except (OSError, KeyError, ValueError, RuntimeError):
        return {}, 0, 0


SLICE_S = 0.005  # CPU time the writer runs between two looks at its file


def _cpu_s(pid: int) -> float:
    """CPU time the process's threads have run (s), to the nanosecond."""
    total = 0
    for task in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{task}/schedstat") as f:
                total += int(f.read().split()[0])
        except (FileNotFoundError, ProcessLookupError):
            pass  # a thread that has just ended
    return total * 1e-9


def _stopped(pid: int) -> bool:
    with open(f"/proc/{pid}/stat") as f:
        return f.read().rsplit(")", 1)[1].split()[0] in ("T", "t", "Z")


def _kill_when(args, out, hit, timeout_s=300.0):
    """Start the CLI and SIGKILL it once ``hit(state, cycle_rows)`` holds of a file this
    attempt has begun writing; "killed" or its exit status.

    The loading runs ~5,000 cycles per wall second on the simulated rig, faster than a poll
    can follow, so the writer runs in slices of ``SLICE_S`` of its own CPU time (not wall
    time, which a loaded machine stretches) and the file is read while it is stopped
    (SIGSTOP): the kill lands at the state ``hit`` saw, never a stage later."""
    attempts0 = _where(out)[2] if out.exists() else 0
    proc = subprocess.Popen(CLI + args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            stdin=subprocess.DEVNULL)
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline:
            budget, wall = _cpu_s(proc.pid) + SLICE_S, time.monotonic() + 0.5
            os.kill(proc.pid, signal.SIGCONT)
            while _cpu_s(proc.pid) < budget and proc.poll() is None \
                    and time.monotonic() < wall:  # (a writer that waits uses no CPU)
                time.sleep(0.0005)
            os.kill(proc.pid, signal.SIGSTOP)
            while not _stopped(proc.pid):
                time.sleep(0.0005)
            if proc.poll() is not None:
                return proc.returncode
            if out.exists():
                state, rows, attempts = _where(out)
                if attempts > attempts0 and hit(state, rows):
                    os.kill(proc.pid, signal.SIGKILL)
                    proc.wait(30)
                    return "killed"
        raise TimeoutError(args)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(30)


def test_a_campaign_killed_in_every_stage_loses_and_repeats_no_cycle(tmp_path):
    # a failure names its seed; SNAPBENCH_KILL_SEED=... repeats it
    seed = int(os.environ.get("SNAPBENCH_KILL_SEED") or int.from_bytes(os.urandom(4), "little"))
    rng = random.Random(seed)
    # 500 cycles short of a stage's end: a 5 ms slice logs ~100 of them
    k1 = rng.randrange(20, STAGE - 500)  # loading cycles logged in the first loading stage
    pv = 5 + rng.randrange(1, 4)  # PV cycles done when the second characterisation is killed
    k2 = STAGE + rng.randrange(10, STAGE - 500)
    stages = [
        ("loading", lambda s, n: n >= k1),
        ("recovery wait", lambda s, n: s.get("phase") == "recover" and s.get("char") == 1),
        ("characterisation", lambda s, n: s.get("phase") == "measure" and s.get("char") == 1
         and s.get("cycle", 0) >= pv),
        ("second loading", lambda s, n: n >= k2),
    ]
    out = tmp_path / "fat.h5"
    args = ["run", "fatigue", "--rig", "sim", "--out", str(out), "--yes",
            "--sim-actuator", SPEC, *KILL_CAMPAIGN]
    landed = {  # what the file must show after each kill: the stage it was meant for
        "loading": lambda s, n: k1 <= n < STAGE,
        "recovery wait": lambda s, n: s.get("phase") == "recover" and n == STAGE,
        "characterisation": lambda s, n: s.get("phase") == "measure" and s.get("char") == 1,
        "second loading": lambda s, n: k2 <= n < 2 * STAGE,
    }
    seen = []
    for name, hit in stages:
        assert _kill_when(args, out, hit) == "killed", (name, seed)
        state, rows, _ = _where(out)
        seen.append((name, state.get("phase"), rows))
        assert landed[name](state, rows), (seed, seen)
        args = ["run", "fatigue", "--resume", str(out), "--yes"]
    p = run(*args, "--json")
    assert p.returncode == 0, (p.stderr, seed, seen)
    res = json.loads(p.stdout)
    r = runfile.read(out)
    assert r.attempts == 5 and not r.damage, (seed, seen)
    # every cycle once, in order, each one reached its plateaus
    assert np.array_equal(r.cycles["cycle"], np.arange(2 * STAGE)), (seed, seen)
    assert np.all(np.diff(r.cycles["t_s"]) > 0) and np.all(r.cycles["reached"] == 1)
    assert res["cycles_completed"] == 2 * STAGE and res["stopped"] is None
    # no cycle a crash image holds (sealed or not) was lost or logged again: each image's
    # summaries are the final file's, row for row
    images = sorted(tmp_path.glob("fat.crashed*.h5"))
    assert len(images) == 4
    unsealed = 0
    for image in images:
        crashed = runfile.read(image)
        unsealed += crashed.trust["unsealed_cycles"]
        assert np.array_equal(r.cycles[:crashed.cycles.size], crashed.cycles), (image.name, seed)
    assert unsealed > 0  # the kills in loading did find unsealed cycles
    # every characterisation, and their thresholds those of the model (as in the first test)
    chars = res["characterisations"]
    assert [c["cycle"] for c in chars] == [0, STAGE, 2 * STAGE]
    assert [c["cycles_measured"] for c in chars] == [5, 5, 5]
    ratio = drift_ratio(r, res)
    y = np.array([c["p_max_kpa"] for c in chars])
    # 0.02 kPa: the model's 0.01 plus what a re-primed, unpreconditioned resume may soften
    assert np.max(np.abs(y - y[0] * ratio)) < 0.02, (y, seed, seen)
    # the recovery wait a crash interrupted still lasted its two hours of rig time
    rec = [s for s in r.seals if s["state"].get("phase") == "recover"
           and s["state"].get("char") == 1]
    until = rec[0]["state"]["until"]
    first_pv = next(e["t_s"] for e in r.events if e["kind"] == "segment"
                    and e["data"].get("loading_cycles") == STAGE)
    assert first_pv >= until - 1e-6


def test_a_motorised_stopcock_turns_without_the_operator(tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_text('[arduino]\nport = "sim"\n[valve]\noutput = "daq"\nfeedback_pin = 0\n'
                   '[stopcock]\nmotor_pin = 12\n')
    out = tmp_path / "m.h5"
    # no --yes: the answer file covers the PV prompts only; the stopcock needs nobody
    answers = tmp_path / "a.json"
    answers.write_text(json.dumps({k: True for k in ("assemble", "degas", "reservoir",
                                                      "close-reservoir")}))
    p = run("run", "fatigue", "--rig", str(rig), "--cycles", "20", "--schedule", "10",
            "--recovery", "1min", "--pv-cycles", "1", "--volume", "600", "--out", str(out),
            "--answers", str(answers), "--json")
    assert p.returncode == 0, p.stderr
    r = runfile.read(out)
    turns = [e["data"]["branch"] for e in r.events if e["kind"] == "stopcock"]
    assert turns == ["loading", "measurement"] * 2
    assert not [e for e in r.events if e["kind"] == "prompt"
                and e["data"]["key"] in ("to-loading", "to-measurement")]
    assert json.loads(p.stdout)["cycles_completed"] == 20


def test_a_valve_on_pwm_cannot_time_the_loading(tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_text('[arduino]\nport = "sim"\n[valve]\noutput = "pwm"\n')
    p = run("run", "fatigue", "--rig", str(rig), "--out", str(tmp_path / "x.h5"), "--yes")
    assert p.returncode == 2 and 'valve.output = "daq"' in p.stderr


@pytest.mark.parametrize("fault, needle", [("daq-timeout@1000s", "DAQ read timed out"),
                                           ("disconnect@1000s", "serial link")])
def test_a_lost_instrument_stops_the_loading_and_keeps_its_cycles(tmp_path, fault, needle):
    out = tmp_path / "lost.h5"
    # the loading runs from 538 s: the fault falls some 46 cycles into it
    p = run("run", "fatigue", "--rig", "sim", "--cycles", "600", "--schedule", "300", "--out",
            str(out), "--yes", "--sim-fault", fault)
    assert p.returncode == 1 and needle in p.stderr, p.stderr
    assert len(said(p.stderr)) == 1
    r = runfile.read(out)
    assert not r.damage and 30 <= r.cycles.size <= 50
    assert np.array_equal(r.cycles["cycle"], np.arange(r.cycles.size))
    res = json.loads(run("analyze", str(out), "--json").stdout)
    assert res["cycles_completed"] == r.cycles.size and needle in res["stopped"]
