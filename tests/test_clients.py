"""Firmata clients snapbench did not write, against `snapbench sim serve --pty`: firmata.js
(npm `firmata` 2.3, what Johnny-Five uses) with its default options, and pyfirmata2 on its
own. Each connects, reads a pin and, for firmata.js, moves the stepper."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
CLIENT = Path(__file__).resolve().parent / "clients" / "firmata_client.js"
CLI = [sys.executable, "-m", "snapbench.cli"]


def _node_modules() -> Path | None:
    for cand in [REPO / "build" / "node" / "node_modules",
                 *(Path(p) for p in os.environ.get("NODE_PATH", "").split(os.pathsep) if p)]:
        if (cand / "firmata" / "package.json").exists():
            return cand
    return None


@pytest.fixture
def served():
    proc = subprocess.Popen(CLI + ["sim", "serve", "--pty"], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    try:
        yield proc.stdout.readline().split()[1]
    finally:
        proc.terminate()
        proc.wait(10)


def test_firmata_js_with_its_default_options_reaches_ready_and_moves_the_stepper(served):
    modules = _node_modules()
    if shutil.which("node") is None or modules is None:
        pytest.skip("firmata.js: needs node and `npm install --prefix build/node firmata@2.3`")
    p = subprocess.run(["node", str(CLIENT), served], capture_output=True, text=True,
                       timeout=60, env={**os.environ, "NODE_PATH": str(modules)})
    assert p.returncode == 0, p.stdout + p.stderr
    out = json.loads(p.stdout)
    assert out["ready"] and out["firmware"] == "snapbench" and out["version"] == [3, 4]
    assert out["pins"] == 20 and out["analogPins"] == [14, 15, 16, 17, 18, 19]
    assert out["a0"] == 0 and out["key"] == 0  # the valve vented, no key pressed
    assert out["moved_to"] == 25 and out["reported"] == 25


def test_pyfirmata2_on_its_own_reads_a_pin(served):
    """Plain pyfirmata2 with its Uno layout (as the drivers open it: its capability-based
    setup cannot parse ConfigurableFirmata's reply, which lists PULLUP between INPUT and
    OUTPUT; the real firmware sends the same bytes): the A0 report and a key pin's digital
    report both arrive."""
    import pyfirmata2

    pyfirmata2.pyfirmata2.BOARD_SETUP_WAIT_TIME = 0.3
    board = pyfirmata2.Arduino(served)
    try:
        assert board.firmware == "snapbench"
        got = {"a0": threading.Event(), "key": threading.Event()}
        board.analog[0].register_callback(lambda v: got["a0"].set())
        board.analog[0].enable_reporting()
        key = board.get_pin("d:5:i")
        key.register_callback(lambda v: got["key"].set())
        board.digital_ports[0].enable_reporting()  # asked again now that somebody listens
        board.samplingOn(10)
        assert got["a0"].wait(10) and got["key"].wait(10)
    finally:
        board.exit()
