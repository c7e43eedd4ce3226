"""Every simulated fault, switched on from the CLI, and hardware that is not there: a safe rig,
one line that says why, a non-zero exit and the data up to the fault kept in the run file."""

import os
import signal
import subprocess
import sys
import time

import crash
import numpy as np
import pytest

from snapbench.records import runfile

CLI = [sys.executable, "-m", "snapbench.cli"]


def run(*args, timeout=300):
    return subprocess.run(CLI + list(args), capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """The same run without a fault (the simulated rig is deterministic)."""
    out = tmp_path_factory.mktemp("clean") / "clean.h5"
    p = run("run", "pv", "--out", str(out), "--yes", "--cycles", "1")
    assert p.returncode == 0, p.stderr
    return runfile.read(out)


@pytest.mark.parametrize("spec,fault_at,instrument,words,pump", [
    ("disconnect@100s", 100.0, "pump", "serial link was lost", "unknown"),
    ("daq-timeout@100s", 100.0, "transducer", "DAQ read timed out", "stopped"),
    ("saturate@100s", 100.0, "transducer", "sensor saturated", "stopped"),
    ("valve-stuck=20kPa@100s", 100.0, "valve", "after being told to vent", "stopped"),
    ("leak=0.05", None, "circuit", "µL lost over preconditioning cycle 2", "stopped"),
    ("burst=10kPa", None, "actuator", "pressure collapsed", "stopped"),
])
def test_each_simulated_fault_stops_the_run_safely(tmp_path, clean, spec, fault_at, instrument,
                                                     words, pump):
    out = tmp_path / "r.h5"
    p = run("run", "pv", "--out", str(out), "--yes", "--sim-fault", spec)
    assert p.returncode == 1
    sim, *lines = p.stderr.strip().splitlines()
    assert sim.startswith("SIM  arduino, pump, transducer, valve, keys: the built-in simulated")
    assert len(lines) == 1 and lines[0].startswith(f"fault: {instrument}: "), p.stderr
    assert words in lines[0] and "Traceback" not in p.stderr
    r = runfile.read(out)
    assert r.status == "aborted" and r.damage is None
    kinds = [e["kind"] for e in r.events]
    assert kinds.count("fault") == 1 and kinds[-1] == "safe"
    fault = r.events[kinds.index("fault")]["data"]
    assert fault["instrument"] == instrument
    safe = r.events[-1]["data"]
    assert safe["pump"] == pump
    if instrument == "valve":
        assert safe["valve_kpa"] == pytest.approx(20.0, abs=0.5)  # told so: "shut the supply"
        assert "shut the compressed-air supply by hand" in lines[0]
    elif pump == "stopped":
        assert safe["valve_kpa"] == pytest.approx(0.0, abs=0.5)
    # the data up to the fault: every row kept, the clock continuous within each stroke
    t = r.samples["t_s"]
    assert t.size > 50 and np.all(np.diff(t) > 0)
    for s in np.unique(r.samples["stroke"][r.samples["phase"] == 1]):
        ts = t[(r.samples["stroke"] == s) & (r.samples["phase"] == 1)]
        assert np.allclose(np.diff(ts), 2.0833333 / 50.0, rtol=1e-6)  # one row per pump step
    if fault_at is not None:
        # found at once, except the valve: it is checked at every checkpoint (each cycle, 48 s)
        late = 48.3 if instrument == "valve" else 0.2
        assert fault_at - 3.0 <= t[-1] <= fault_at + late
    # the values: up to the fault the rows are those of the same run without it
    if instrument != "circuit":
        c = clean.samples
        n = t.size
        same = np.ones(n, bool)
        for k in ("t_s", "volume_ul", "p_kpa", "cycle", "stroke", "phase"):
            same &= r.samples[k] == c[k][:n]
        first_diff = int(np.argmin(same)) if not same.all() else n
        before = (int(np.sum(c["t_s"][:n] < fault_at - 0.1)) if fault_at is not None
                  else int(np.argmax(c["p_kpa"] > 10.0)))  # the burst pressure
        assert first_diff >= before > 50, (first_diff, before)


def test_a_small_leak_is_reported(tmp_path):
    """0.05 µL/s per kPa: the volume balance of the second preconditioning cycle (the first with one before it) catches it."""
    out = tmp_path / "r.h5"
    p = run("run", "pv", "--out", str(out), "--yes", "--sim-fault", "leak=0.005")
    assert p.returncode == 1 and "(a leak" in p.stderr
    lost = [e["data"]["lost_ul"] for e in runfile.read(out).events if e["kind"] == "balance"]
    assert lost[-1] > 3.0 and all(x > 1.0 for x in lost)


def test_faults_in_the_rig_config_are_rehearsed_too(tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_text('name = "rehearsal"\n[arduino]\nport = "sim"\n[sim]\nfaults = ["burst=10kPa"]\n')
    p = run("run", "pv", "--rig", str(rig), "--out", str(tmp_path / "r.h5"), "--yes")
    assert p.returncode == 1 and "fault: actuator" in p.stderr


@pytest.mark.parametrize("spec,needle", [
    ("leak", "needs a value"), ("burst@3s", "takes no time"), ("teleport@3", "NAME one of"),
    ("disconnect=5@3", "takes no value"), ("leak=-1", "must be positive"),
    ("disconnect@3d", "time units"), ("leak=0.05kPa", "ul/s/kpa"),
])
def test_bad_fault_specs_exit_2_before_anything_runs(tmp_path, spec, needle):
    p = run("run", "pv", "--out", str(tmp_path / "r.h5"), "--yes", "--sim-fault", spec)
    assert p.returncode == 2 and needle in p.stderr and len(p.stderr.splitlines()) == 1
    assert not (tmp_path / "r.h5").exists()


def test_no_daq_driver_on_a_real_rig_is_one_line(tmp_path):
    """This machine has nidaqmx but not NI's driver: a real rig config says so in one line."""
    rig = tmp_path / "rig.toml"
    rig.write_text('[arduino]\nport = "/dev/ttyACM0"\n')
    p = run("run", "pv", "--rig", str(rig), "--out", str(tmp_path / "r.h5"), "--yes")
    assert p.returncode == 1 and "Traceback" not in p.stderr
    assert p.stderr.strip().splitlines() == [p.stderr.strip()]
    assert "NI-DAQmx driver is not installed" in p.stderr and "--rig sim" in p.stderr
    assert not (tmp_path / "r.h5").exists()


def test_a_board_that_does_not_answer(tmp_path):
    """A serial port with nothing behind it that speaks Firmata: rig check names it."""
    master, slave = os.openpty()
    try:
        rig = tmp_path / "rig.toml"
        rig.write_text(f'[arduino]\nport = "{os.ttyname(slave)}"\nsetup_wait_s = 0.1\n')
        p = run("rig", "check", "--rig", str(rig), timeout=60)
        assert p.returncode == 1
        rows = dict(line.split(None, 1) for line in p.stdout.splitlines())
        assert rows["arduino"].startswith("FAIL") and "no reply to a version query" in rows["arduino"]
        assert rows["pump"].startswith("FAIL  not checked")
    finally:
        os.close(master)
        os.close(slave)


def _sigint_as_at_a_terminal():
    # a shell starts background jobs with SIGINT ignored, and a child inherits that (CI run
    # as `./.ci/run &` does): the tests of Ctrl-C start their command as a terminal would
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("moment", [("s", 0.4), ("s", 0.9), ("rows", 200),
                                    ("rows", crash.ROWS_PRECONDITION + 200)])
def test_ctrl_c_at_any_moment_ends_in_one_line(tmp_path, moment):
    """Ctrl-C while importing, connecting, preconditioning or measuring (the last two found
    by the rows in the file: a whole simulated run takes about 2 s here): one line, no
    traceback, and whatever run file exists is readable."""
    out = tmp_path / "r.h5"
    proc = subprocess.Popen(CLI + ["run", "pv", "--out", str(out), "--yes"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL, preexec_fn=_sigint_as_at_a_terminal)
    kind, n = moment
    if kind == "s":
        time.sleep(n)
    else:
        while proc.poll() is None and (not out.exists() or crash._state(out)[0] < n):
            time.sleep(0.005)
    assert proc.poll() is None, "the run ended before the Ctrl-C"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert "Traceback" not in err and "Exception ignored" not in err, err
    lines = [x for x in err.splitlines() if x.strip() and not x.startswith("SIM  ")]
    assert len(lines) <= 2, err  # the pause notice, then the line that says how it ended
    # 130, or death by SIGINT itself (-2 here, which a shell reports as 130 too)
    assert proc.returncode in (1, 130, -2)
    if out.exists():
        r = runfile.read(out)
        assert r.status in ("aborted", "complete") and r.damage is None
        assert "resume" not in lines[-1] or r.status == "aborted"


def test_ctrl_c_while_the_command_is_still_importing_is_one_line(tmp_path):
    """SIGINT delivered at a fixed point of the CLI's own imports (when its first submodule
    is about to be imported), not by a race against the clock: one line, status 130, no
    traceback."""
    code = (
        "import os, signal, sys\n"
        "class Hook:\n"
        "    def find_spec(self, name, path, target=None):\n"
        "        if name == 'snapbench.cli.common':\n"
        "            os.kill(os.getpid(), signal.SIGINT)\n"
        "        return None\n"
        "sys.meta_path.insert(0, Hook())\n"
        "sys.argv = ['snapbench', 'run', 'pv', '--out', 'never.h5', '--yes']\n"
        "import runpy\n"
        "runpy.run_module('snapbench.cli', run_name='__main__')\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       stdin=subprocess.DEVNULL, preexec_fn=_sigint_as_at_a_terminal,
                       cwd=tmp_path)
    assert p.stderr == "interrupted\n" and p.returncode == 130, p.stderr[-400:]


def test_the_measurement_compares_each_cycle_with_the_one_before(tmp_path):
    """A leak that starts in the measurement, small enough to pass (about 1.3 µL a cycle,
    under the 3 µL a cycle may lose): every measured cycle's balance says what the circuit
    lost in that cycle, which the record gives independently (the leak's rate times the
    integral of the pressure over the cycle), and the run completes. Compared with the first
    measured cycle instead, the losses would add up and stop the run at its third cycle."""
    rate = 0.004  # µL/s per kPa
    out = tmp_path / "r.h5"
    p = run("run", "pv", "--out", str(out), "--yes", "--cycles", "6",
            "--sim-fault", f"leak={rate}@378s")
    assert p.returncode == 0, p.stderr
    r = runfile.read(out)
    m = r.measurement()
    assert m["t_s"][0] < 378 < m["t_s"][m["cycle"] == 1][0]  # it began in the first cycle
    dt = 2.0833333 / 50.0  # each step's dwell at 50 µL/s
    balances = [e["data"] for e in r.events
                if e["kind"] == "balance" and e["data"]["phase"] == "measurement"]
    assert [b["cycle"] for b in balances] == [1, 2, 3, 4, 5]
    for b in balances:
        lost = rate * np.sum(m["p_kpa"][m["cycle"] == b["cycle"]]) * dt
        assert 1.0 < lost < 3.0
        assert b["lost_ul"] == pytest.approx(lost, rel=0.25), b
