"""Every script in examples/ runs as a notebook user would copy it, and finds what is true
on the simulated rig."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(script: str, *args, cwd) -> str:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    p = subprocess.run([sys.executable, str(ROOT / "examples" / script), *map(str, args)],
                       cwd=cwd, capture_output=True, text=True, timeout=600, env=env)
    assert p.returncode == 0, p.stderr[-2000:]
    return p.stdout


def test_characterise_three_actuators_on_one_plot(tmp_path):
    _run("characterise_three.py", tmp_path, cwd=tmp_path)
    assert (tmp_path / "three.png").stat().st_size > 20_000
    import snapbench as sb

    got = {n: sb.analyze(tmp_path / f"{n}.h5")["p_max_kpa"] for n in "ABC"}
    assert got["A"] == pytest.approx(9, abs=0.2) and got["C"] == pytest.approx(18, abs=0.2)


def test_flow_sweep_slope_has_its_error(tmp_path):
    out = _run("flow_sweep_slope.py", tmp_path, cwd=tmp_path)
    slopes = re.findall(r"dp_(max|min)/dQ = ([-+][\d.]+) ± ([\d.]+) Pa", out)
    assert len(slopes) == 2
    for _, b, se in slopes:
        # the simulated actuator is rate-independent but for its viscous lag: a few Pa per
        # µL/s at most, known to a fraction of a Pa
        assert abs(float(b)) < 5 and 0 < float(se) < 1


def test_melody_typed_as_notes_is_designed_and_plays(tmp_path):
    out = _run("melody_design.py", "E4 E4 F4 G4 G4 F4 E4 D4 C4 C4 D4 E4 E4 D4 D4",
               cwd=tmp_path)
    assert "the melody's 15 notes play" in out
    assert len(re.findall(r"theta_s\s+[\d.]+ deg", out)) == 5
