"""Piano performance (S7.4, S8, Fig. 4F) end to end on the simulated rig, through the CLI.

The simulated piano's six actuators carry thresholds in the Table S5 orderings; each is
PV-characterised first and the performance is planned from what was measured. Truth: the
melody itself, note for note, and the configured thresholds (the PV analysis within 0.5 %,
its accuracy on the simulated rig, tests/test_runs.py).
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from snapbench.design.sequence.melodies import BUILTIN
from snapbench.records import runfile

CLI = [sys.executable, "-m", "snapbench.cli"]
PIANO = {"G4": (9.0, 3.6), "A4": (12.0, 5.6), "D4": (16.8, 1.5), "B4": (20.8, 7.6),
         "C5": (29.2, 9.6), "D5": (32.6, 11.6)}  # the CLI's default --sim-piano


def run(*args, cwd=None, timeout=600):
    return subprocess.run(CLI + list(args), capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL, cwd=cwd)


@pytest.fixture(scope="module")
def ode(tmp_path_factory):
    d = tmp_path_factory.mktemp("piano")
    p = run("run", "piano", "--rig", "sim", "--melody", "ode-to-joy", "--out", "PIANO.h5",
            "--yes", "--json", cwd=d)
    assert p.returncode == 0, p.stderr
    return d, json.loads(p.stdout.splitlines()[0]), p


def test_ode_to_joy_plays_all_62_notes(ode):
    d, res, _ = ode
    melody = BUILTIN["ode-to-joy"]
    assert len(melody) == 62
    assert res["intended"] == melody and res["played"] == melody and res["correct"]
    assert res["s_max"] == ["G4", "A4", "D4", "B4", "C5", "D5"]
    assert res["s_min"] == ["D4", "G4", "A4", "B4", "C5", "D5"]
    assert res["preparation"]["played"] == res["preparation"]["intended"]
    assert len(res["inter_onset_s"]) == 61 and min(res["inter_onset_s"]) > 0
    # every snap came within its step: the steps are long enough for the valve's lag
    assert 0 < res["min_interval_s"] < res["step_s"]
    for note, (pmax, pmin) in PIANO.items():
        th = res["thresholds"][note]
        assert th["p_max_kpa"] == pytest.approx(pmax, rel=0.005), note
        assert th["p_min_kpa"] == pytest.approx(pmin, rel=0.005, abs=0.02), note
        assert (d / f"PIANO.{note}.pv.h5").exists()


def test_the_performance_file_midi_and_figure(ode):
    d, res, p = ode
    r = runfile.read(d / "PIANO.h5")
    assert r.attrs["protocol"] == "piano" and r.status == "complete"
    keys = [e for e in r.events if e["kind"] == "key"]
    assert sum(e["data"]["edge"] == "press" for e in keys) == 62 + len(
        res["preparation"]["played"])
    stream = r.samples["phase"] == 2
    assert stream.sum() > 0.9 * res["steps"] * res["step_s"] * 50  # 50 means a second
    again = run("analyze", str(d / "PIANO.h5"), "--json")
    assert again.returncode == 0 and json.loads(again.stdout) == res
    # the MIDI file replays what sounded (keys held while others press: several at once), the
    # preparation's notes, then the melody
    import mido

    from snapbench.design.sequence.melodies import note_name

    ons = [note_name(m.note) for m in mido.MidiFile(d / "PIANO.mid").tracks[0]
           if m.type == "note_on" and m.velocity > 0]
    assert ons == res["preparation"]["played"] + res["played"]
    fig = d / "f4.png"
    f = run("figure", str(d / "PIANO.h5"), "--out", str(fig))
    assert f.returncode == 0 and fig.stat().st_size > 10_000


def _thresholds(tmp_path, **change):
    th = {n: {"p_max_kpa": a, "p_min_kpa": b, "p_max_std_kpa": 0.002, "p_min_std_kpa": 0.002}
          for n, (a, b) in PIANO.items()}
    for n, (a, b) in change.items():
        th[n].update(p_max_kpa=a, p_min_kpa=b)
    f = tmp_path / "th.json"
    f.write_text(json.dumps(th))
    return f


@pytest.mark.parametrize("notes, change, needle", [
    ("G4 D4 A4", {}, "cannot play this melody"),  # outside the orderings
    ("G4 A4 D4 G4", {"D4": (16.8, 0.0)}, "a vacuum the valve cannot make"),
    ("G4 A4 G4 A4", {"A4": (9.9, 5.6)}, "too close to separate"),
    ("G4 A4 D5 G4", {"D5": (59.8, 11.6)}, "above the valve's ceiling"),
])
def test_a_performance_the_valve_cannot_make_is_refused_before_it_moves(tmp_path, notes,
                                                                        change, needle):
    out = tmp_path / "P.h5"
    p = run("run", "piano", "--rig", "sim", "--notes", notes, "--thresholds",
            str(_thresholds(tmp_path, **change)), "--out", str(out), "--yes")
    assert p.returncode == 1, p.stderr
    assert needle in p.stderr and "the valve has not moved" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and not out.exists()


def test_out_of_order_actuators_are_named(tmp_path):
    # A4's p_max measured below G4's: the melody needs it above
    p = run("run", "piano", "--rig", "sim", "--melody", "ode-to-joy", "--thresholds",
            str(_thresholds(tmp_path, A4=(8.0, 5.6))), "--out", str(tmp_path / "P.h5"),
            "--yes")
    assert p.returncode == 1
    assert "p_max of G4 (9.00 kPa) must be below A4's (8.00 kPa)" in p.stderr


def test_a_measured_actuator_that_needs_a_vacuum_is_refused(tmp_path):
    # the PDMS design's D4 (p_min 0.00 kPa): characterised, then refused before the valve moves
    p = run("run", "piano", "--rig", "sim", "--sim-piano", "G4=9/3.6 A4=12/5.6 D4=16.8/0.0",
            "--notes", "G4 A4 D4 G4", "--pv-cycles", "1", "--out", "P.h5", "--yes",
            cwd=tmp_path)
    assert p.returncode == 1, p.stderr
    assert "resetting D4" in p.stderr and "vacuum" in p.stderr
    assert (tmp_path / "P.D4.pv.h5").exists() and not (tmp_path / "P.h5").exists()


@pytest.mark.parametrize("args, needle", [
    (["--melody", "fur-elise"], "unknown melody"),
    ([], "give the melody once"),
    (["--melody", "ode-to-joy", "--notes", "G4"], "give the melody once"),
    (["--notes", "G4", "--sim-piano", "G4=3/9"], "p_max must exceed p_min"),
    (["--notes", "G4", "--sim-piano", "G4:9"], "--sim-piano item"),
    (["--notes", "G4", "--step", "0"], "--step"),
    (["--midi", "missing.mid"], "MIDI file not found"),
])
def test_bad_performances_are_one_line_and_exit_2(tmp_path, args, needle):
    p = run("run", "piano", "--rig", "sim", "--out", str(tmp_path / "P.h5"), "--yes", *args)
    assert p.returncode == 2, p.stderr
    assert needle in p.stderr and "Traceback" not in p.stderr


def test_thresholds_files_are_untrusted(tmp_path):
    f = tmp_path / "th.json"
    for text in ("[1, 2]", "{\"G4\": {\"p_max_kpa\": \"x\"}}", "{not json"):
        f.write_text(text)
        p = run("run", "piano", "--rig", "sim", "--notes", "G4", "--thresholds", str(f),
                "--out", str(tmp_path / "P.h5"), "--yes")
        assert p.returncode == 2 and "--thresholds" in p.stderr, (text, p.stderr)


def test_a_spread_wider_than_the_gap_widens_the_margin():
    """Each threshold keeps max(gap/2, 3 sigma) from a level: with A's p_max measured at
    10 ± 0.5 kPa (3 sigma = 1.5 kPa, more than gap/2 = 0.9) and B's at 14 kPa exactly, the
    level that raises A sits midway between 10 + 1.5 and 14 - 0.9; two thresholds 2.5 kPa
    apart with 0.5 kPa spreads (3.0 kPa of margins) cannot be separated."""
    from snapbench.design.performance import Measured, Refused, place_levels

    th = {"A": Measured(10.0, 2.0, 0.5, 0.0), "B": Measured(14.0, 4.0, 0.0, 0.0)}
    level, _ = place_levels([("up", "A"), ("up", "B")], th, gap_kpa=1.8)
    assert level == pytest.approx(((10.0 + 3 * 0.5) + (14.0 - 1.8 / 2)) / 2)
    th = {"A": Measured(10.0, 2.0, 0.5, 0.0), "B": Measured(12.5, 4.0, 0.5, 0.0)}
    with pytest.raises(Refused, match="too close to separate"):
        place_levels([("up", "A"), ("up", "B")], th, gap_kpa=1.8)
