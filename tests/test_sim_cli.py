"""`snapbench sim serve --pty` in another process, driven by plain pyfirmata2; `rig check`."""

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from snapbench.instruments import firmata_codec as fc


def test_rig_check_sim_reports_every_instrument():
    p = subprocess.run([sys.executable, "-m", "snapbench.cli", "rig", "check"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    names = [line.split()[0] for line in p.stdout.splitlines()]
    assert names == ["arduino", "pump", "transducer", "valve", "keys"]
    # the built-in rig is all simulation: every row says SIM, and no pty is shown as a port
    assert all(line.split()[1] == "SIM" for line in p.stdout.splitlines())
    assert "/dev/pts" not in p.stdout


def test_rig_check_bad_config_exit_2(tmp_path):
    f = tmp_path / "rig.toml"
    f.write_text('[arduino]\nport = "/dev/ttyACM0"\nbaud = 12345\n')
    p = subprocess.run([sys.executable, "-m", "snapbench.cli", "rig", "check", "--rig", str(f)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "arduino.baud = 12345" in p.stderr


def test_rig_check_missing_port_fails_with_advice(tmp_path):
    f = tmp_path / "rig.toml"
    f.write_text('[arduino]\nport = "/dev/snapbench-missing"\nsetup_wait_s = 0.1\n')
    p = subprocess.run([sys.executable, "-m", "snapbench.cli", "rig", "check", "--rig", str(f)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 1
    assert "arduino" in p.stdout and "FAIL" in p.stdout and "USB cable" in p.stdout


def test_sim_serve_speaks_firmata_to_every_client_in_turn():
    """Two pyfirmata2 clients one after the other: each is greeted with the firmware name (the
    board resets when a client opens the port) and each moves the stepper in real time."""
    import pyfirmata2

    proc = subprocess.Popen([sys.executable, "-m", "snapbench.cli", "sim", "serve", "--pty",
                             "--actuator", "pmax=13.29kPa pmin=4.28kPa"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline().split()
        assert first[0] == "PTY" and os.path.exists(first[1])
        pyfirmata2.pyfirmata2.BOARD_SETUP_WAIT_TIME = 0.3
        for client in range(2):
            board = pyfirmata2.Arduino(first[1])
            done = threading.Event()
            got = []

            def on_stepper(*data):
                got.append(list(data))
                if data[0] == fc.STEPPER_MOVE_COMPLETE:
                    done.set()

            board.add_cmd_handler(fc.ACCELSTEPPER, on_stepper)
            board.samplingOn(5)
            assert board.firmware == "snapbench", f"client {client + 1}"
            board.send_sysex(fc.ACCELSTEPPER, fc.stepper_config(0, 2, 3))
            board.send_sysex(fc.ACCELSTEPPER, fc.stepper_speed(0, 100.0))
            t0 = time.monotonic()
            board.send_sysex(fc.ACCELSTEPPER, fc.stepper_step(0, -25))
            assert done.wait(30.0)
            elapsed = time.monotonic() - t0
            assert fc.decode_signed(got[-1][2:7]) == -25  # from 0: a fresh board each time
            assert elapsed >= 0.2  # real time: the move's simulated duration is 0.25 s
            board.exit()
    finally:
        proc.terminate()
        proc.wait(10)


def test_the_documented_rig_config_passes_rig_check_against_sim_serve(tmp_path):
    """docs/instruments.md's example config, with the pty and DAQ socket `sim serve` prints:
    every instrument OK through the drivers' hardware code path (pyfirmata2 on the pty, the
    nidaqmx subset over the socket), from another process."""
    import re

    doc = (Path(__file__).parent.parent / "docs" / "instruments.md").read_text()
    toml = re.search(r"```toml\n(.*?)```", doc, re.S).group(1)
    assert 'port = "/dev/ttyACM0"' in toml and 'backend = "nidaqmx"' in toml
    proc = subprocess.Popen([sys.executable, "-m", "snapbench.cli", "sim", "serve", "--pty"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        pty = proc.stdout.readline().split()[1]
        daq = proc.stdout.readline().split()[1]
        rig = tmp_path / "rig.toml"
        rig.write_text(toml.replace('"/dev/ttyACM0"', f'"{pty}"')
                       .replace('backend = "nidaqmx"', f'backend = "{daq}"'))
        p = subprocess.run([sys.executable, "-m", "snapbench.cli", "rig", "check", "--rig",
                            str(rig)], capture_output=True, text=True, timeout=120)
        assert p.returncode == 0, p.stdout + p.stderr
        rows = [line.split()[:2] for line in p.stdout.splitlines()]
        # the DAQ behind the socket is a simulation, and the row says so; the board on the pty
        # cannot be told from hardware by its bytes (that is the point of `sim serve`)
        assert rows == [["arduino", "OK"], ["pump", "OK"], ["transducer", "SIM"],
                        ["valve", "OK"], ["keys", "OK"]]
    finally:
        proc.terminate()
        assert proc.wait(10) == 0
    assert not Path(daq[4:]).exists()  # the socket is cleaned up


def test_a_missing_simulated_daq_is_one_line(tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_text('[arduino]\nport = "/dev/null-nothing"\n[daq]\nbackend = "sim:/nonexistent/s"\n')
    p = subprocess.run([sys.executable, "-m", "snapbench.cli", "run", "pv", "--rig", str(rig),
                        "--out", str(tmp_path / "r.h5"), "--yes"], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 1 and "no simulated DAQ at /nonexistent/s" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def _run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "snapbench.cli", *args], capture_output=True,
                          text=True, timeout=120, cwd=cwd, stdin=subprocess.DEVNULL)


def test_a_rig_file_that_names_no_port_is_refused(tmp_path):
    """An empty file, or docs/instruments.md's hardware example with its port line removed,
    would otherwise become the simulated rig and print OK on every line (and `run pv` would
    complete a whole simulation): both are one line, exit 2, before anything connects."""
    import re

    empty = tmp_path / "empty.toml"
    empty.write_text("")
    doc = (Path(__file__).parent.parent / "docs" / "instruments.md").read_text()
    toml = re.search(r"```toml\n(.*?)```", doc, re.S).group(1)
    portless = tmp_path / "bench.toml"
    portless.write_text("\n".join(line for line in toml.splitlines()
                                  if not line.startswith("port =")))
    for rig in (empty, portless):
        for args in (["rig", "check", "--rig", str(rig)],
                     ["run", "pv", "--rig", str(rig), "--out", str(tmp_path / "r.h5"), "--yes"]):
            p = _run(*args)
            assert p.returncode == 2 and "no [arduino] port" in p.stderr, (args, p.stderr)
            assert len(p.stderr.strip().splitlines()) == 1 and not p.stdout
    assert not (tmp_path / "r.h5").exists()


@pytest.mark.parametrize("spec", ["pmax=-kPa pmin=4.28kPa", "pmax=13.29kPa pmin=40ebar",
                                  "pmax=13.29kPa pmin=4.28kPa viscous=0.001.001",
                                  "pmax=13.29kPa pmin=4.28kPa folds=1e999"])
def test_sim_actuator_values_are_read_by_the_checked_number_reader(tmp_path, spec):
    """Values the spec's pattern takes but float() refuses (or makes infinite): one line and
    exit 2, from the option and from a rig file's [sim] actuator, for `run pv` and for
    `rig check`, which validates the [sim] section too."""
    p = _run("run", "pv", "--out", str(tmp_path / "r.h5"), "--yes", "--sim-actuator", spec)
    assert p.returncode == 2 and "is not a finite number" in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "internal error" not in p.stderr
    rig = tmp_path / "rig.toml"
    rig.write_text(f'[arduino]\nport = "sim"\n[sim]\nactuator = "{spec}"\n')
    for args in (["rig", "check", "--rig", str(rig)],
                 ["run", "pv", "--rig", str(rig), "--out", str(tmp_path / "r.h5"), "--yes"]):
        p = _run(*args)
        assert p.returncode == 2 and "is not a finite number" in p.stderr, (args, p.stderr)
        assert len(p.stderr.strip().splitlines()) == 1 and not p.stdout
