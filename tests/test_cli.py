"""CLI contract of `snapbench design`: output shape and exit codes (0 / 1 / 2)."""

import json
import subprocess
import sys

import pytest

from snapbench.design.sequence import melodies


def run(*args):
    p = subprocess.run(
        [sys.executable, "-m", "snapbench.cli", *args], capture_output=True, text=True, timeout=300
    )
    return p.returncode, p.stdout, p.stderr


def test_ode_to_joy_json():
    rc, out, err = run("design", "sequence", "--melody", "ode-to-joy", "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert set(d) == {"sequence", "alphabet", "explored", "solution_count", "count_exact",
                      "solutions"}
    assert d["count_exact"] is True
    assert d["alphabet"] == ["D4", "G4", "A4", "B4", "C5", "D5"]
    assert d["solution_count"] == 1 and d["explored"] <= 24
    sol = d["solutions"][0]
    assert sol["s_max"] == ["G4", "A4", "D4", "B4", "C5", "D5"]
    assert sol["s_min"] == ["D4", "G4", "A4", "B4", "C5", "D5"]
    sig = sol["signal"]
    assert sig["start"] == "retracted"
    assert all(step[0] in ("up", "down") and len(step) == 2 for step in sig["performance"])
    assert isinstance(sig["preparation_notes"], list)


def test_notes_with_max_solutions():
    rc, out, _ = run("design", "sequence", "--notes", "A B A C", "--json", "--max-solutions", "3")
    assert rc == 0
    d = json.loads(out)
    assert d["solution_count"] == 17 and len(d["solutions"]) == 3


def test_midi_input(tmp_path):
    p = tmp_path / "ode.mid"
    melodies.write_midi(p, melodies.builtin("ode-to-joy"))
    rc, out, _ = run("design", "sequence", "--midi", str(p), "--json")
    assert rc == 0 and json.loads(out)["solution_count"] == 1


def test_no_solution_exit_1_with_explanation():
    rc, out, err = run("design", "sequence", "--notes", "A B C B A C A", "--json")
    assert rc == 1
    assert json.loads(out)["solution_count"] == 0
    assert "Shortest unplayable passage" in err and "Traceback" not in err


@pytest.mark.parametrize("args", [
    ["design", "sequence", "--melody", "nope"],
    ["design", "sequence", "--notes", "   "],
    ["design", "sequence", "--midi", "/nonexistent.mid"],
    ["design", "sequence"],
    ["design", "stats", "--n", "3", "--h", "5"],
    ["design", "stats", "--n", "5", "--h", "2", "--exhaustive", "--samples", "3"],
])
def test_bad_input_exit_2_one_line(args):
    rc, _, err = run(*args)
    assert rc == 2
    assert "Traceback" not in err
    assert len([line for line in err.splitlines() if line.strip()]) <= 3


def test_polyphonic_midi_exit_2(tmp_path):
    import mido

    mid = mido.MidiFile()
    tr = mido.MidiTrack()
    mid.tracks.append(tr)
    tr.append(mido.Message("note_on", note=60, velocity=64, time=0))
    tr.append(mido.Message("note_on", note=64, velocity=64, time=10))
    p = tmp_path / "chord.mid"
    mid.save(p)
    rc, _, err = run("design", "sequence", "--midi", str(p))
    assert rc == 2 and "polyphonic at bar 1" in err


def test_stats_json_contract():
    rc, out, _ = run("design", "stats", "--n", "9", "--h", "6", "--exhaustive", "--json")
    assert rc == 0
    d = json.loads(out)
    assert set(d) == {"n", "h", "population", "sequences", "feasible", "alpha", "mu", "eta",
                      "exhaustive", "seconds"}
    assert d["population"] == 2646 and d["sequences"] == 2646 and d["exhaustive"] is True
    assert d["feasible"] == 2645


def test_stats_monte_carlo_seeded():
    args = ("design", "stats", "--n", "14", "--h", "5", "--samples", "300", "--seed", "1", "--json")
    a = json.loads(run(*args)[1])
    b = json.loads(run(*args)[1])
    assert a["alpha"] == b["alpha"] and a["exhaustive"] is False and a["sequences"] == 300


def test_weakly_constrained_sequences_answer_with_a_labelled_bound():
    """40 distinct symbols: the first solutions at once, the count a lower bound said so."""
    notes = " ".join(f"s{i}" for i in range(40))
    rc, out, err = run("design", "sequence", "--notes", notes, "--json", "--count-budget", "0.5",
                       "--max-solutions", "5", "--signals", "2")
    assert rc == 0, err
    d = json.loads(out)
    assert d["count_exact"] is False and d["solution_count"] > 10 ** 20
    assert len(d["solutions"]) == 5
    assert [s["signal"] is None for s in d["solutions"]] == [False, False, True, True, True]
    rc, out, _ = run("design", "sequence", "--notes", notes, "--count-budget", "0.5")
    assert "at least" in out and "a lower bound" in out


def test_exact_count_when_it_fits_the_budget():
    rc, out, _ = run("design", "sequence", "--notes", "s0 s1 s2 s3 s4 s5 s6 s7", "--json")
    d = json.loads(out)
    assert d["count_exact"] is True and d["solution_count"] == 873912


@pytest.mark.parametrize("args,needle", [
    (["design", "simulate", "--theta", "46", "--ts-ratio", "0.144", "--out",
      "/nonexistent-dir/x.json"], "does not exist"),
    (["design", "simulate", "--theta", "46", "--ts-ratio", "0.144", "--shapes", "x.pdf"],
     "give a .png or .svg"),
    (["run", "pv", "--out", "/nonexistent-dir/r.h5", "--yes"], "does not exist"),
    (["run", "pv", "--out", "r.txt", "--yes"], "give a .h5 or .hdf5"),
    (["run", "pv", "--out", "r.h5", "--yes", "--sim-actuator", "pmax=-1kPa pmin=-5kPa"],
     "must be positive"),
    (["import", "x.csv", "--out", "/nonexistent-dir/r.h5"], "does not exist"),
    (["design", "chart", "--out", "/nonexistent-dir/c.png"], "does not exist"),
    (["design", "grid", "--n-max", "3", "--plot", "/nonexistent-dir/g.png"], "does not exist"),
    (["design", "study", "--out", "/nonexistent-dir/s.json"], "does not exist"),
    (["design", "invert", "--pmax", "24kPa", "--pmin", "12kPa", "--g", "1000kPa", "--ro",
      "0mm"], "greater than zero"),
    (["design", "invert", "--pmax", "24kPa", "--pmin", "12kPa", "--g", "0kPa"],
     "greater than zero"),
    (["design", "actuators", "--melody", "ode-to-joy", "--ro", "-1mm"], "greater than zero"),
    (["design", "stats", "--n", "30", "--h", "10", "--exhaustive"], "too many"),
])
def test_values_that_make_no_sense_exit_2_before_any_work(tmp_path, args, needle):
    p = subprocess.run([sys.executable, "-m", "snapbench.cli", *args], capture_output=True,
                       text=True, timeout=120, cwd=tmp_path)
    assert p.returncode == 2 and needle in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and not p.stdout
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_a_foreign_json_is_not_a_study(tmp_path):
    f = tmp_path / "sim.json"
    f.write_text(json.dumps({"p": {"infl": [1], "defl": [1]}, "v": {"infl": [1], "defl": [1]}}))
    rc, out, err = run("design", "chart", "--study", str(f), "--out", str(tmp_path / "c.png"))
    assert rc == 2 and "not a study dataset" in err and len(err.splitlines()) == 1


def test_piping_into_head_is_not_an_error():
    """`snapbench ... | head -1`: the reader goes away; exit 0, nothing on stderr."""
    proc = subprocess.Popen([sys.executable, "-m", "snapbench.cli", "design", "sequence",
                             "--notes", " ".join(f"s{i}" for i in range(9)),
                             "--max-solutions", "2000", "--signals", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    first = proc.stdout.readline()
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(60) == 0 and first.startswith(b"sequence:") and err == ""


def test_command_help_is_whole_sentences():
    """click cuts a command's first help line at a full stop: none may end at "Fig." or "S3."."""
    for group in ([], ["design"], ["run"], ["rig"], ["sim"]):
        rc, out, _ = run(*group, "--help")
        listing = out.split("Commands:")[1] if "Commands:" in out else ""
        for line in listing.splitlines():
            assert not line.rstrip().endswith(("Fig.", "S3.", "(S6.1, Fig.", "...")), line


def _every_command(group, path=()):
    import click

    yield path, group
    if isinstance(group, click.Group):
        for name, cmd in group.commands.items():
            yield from _every_command(cmd, (*path, name))


ISSUE_REF = r"(?<![\w&/])#\d+|\bissue \d+"


def test_no_help_and_no_message_names_a_project_issue():
    """Issue numbers mean nothing to a user: none in any command's --help (every group and
    command, walked from the root), nor in any message the CLI or the library can print (the
    strings of every raise and every echo, read from the source)."""
    import ast
    import re
    from pathlib import Path

    from click.testing import CliRunner

    from snapbench.cli import cli

    runner = CliRunner()
    helps = 0
    for path, _ in _every_command(cli):
        out = runner.invoke(cli, [*path, "--help"]).output
        assert not re.search(ISSUE_REF, out), (path, re.search(ISSUE_REF, out))
        helps += 1
    assert helps >= 25  # every group and command there is
    root = Path(__file__).resolve().parent.parent
    said = 0
    for folder in ("snapbench", "protocols", "instruments", "analysis", "design", "mocks"):
        for f in (root / folder).rglob("*.py"):
            tree = ast.parse(f.read_text())
            for node in ast.walk(tree):
                if isinstance(node, ast.Raise) or (
                        isinstance(node, ast.Call) and getattr(node.func, "attr",
                                                               getattr(node.func, "id", ""))
                        in ("echo", "say", "secho", "BadInput", "InstrumentError")):
                    for s in ast.walk(node):
                        if isinstance(s, ast.Constant) and isinstance(s.value, str):
                            said += 1
                            assert not re.search(ISSUE_REF, s.value), (f, s.lineno, s.value)
    assert said > 500


def test_a_voice_of_a_multi_track_midi_file(tmp_path):
    """A piano score's melody (the right hand, track 1) beside chords (track 2): the whole
    file is refused with its voices listed; --track 1 plays; a track that is not there is
    named with those that are."""
    import mido

    mid = mido.MidiFile(type=1)
    tempo = mido.MidiTrack([mido.MetaMessage("track_name", name="Tempo"),
                            mido.MetaMessage("set_tempo", tempo=600_000)])
    rh = mido.MidiTrack([mido.MetaMessage("track_name", name="Right hand")])
    for n in (76, 75, 76, 75, 76, 71, 74, 72, 69):  # Für Elise, bars 1-2
        rh += [mido.Message("note_on", note=n, velocity=64, time=0),
               mido.Message("note_off", note=n, velocity=0, time=240)]
    lh = mido.MidiTrack([mido.MetaMessage("track_name", name="Left hand")])
    for chord in ((45, 52), (57, 60)):
        lh += [mido.Message("note_on", note=n, velocity=50, time=0, channel=1) for n in chord]
        lh += [mido.Message("note_off", note=n, velocity=0, time=480 * (i == 0), channel=1)
               for i, n in enumerate(chord)]
    mid.tracks += [tempo, rh, lh]
    p = tmp_path / "elise.mid"
    mid.save(p)
    rc, _, err = run("design", "sequence", "--midi", str(p))
    assert rc == 2 and "polyphonic" in err and "2 voices" in err
    assert "track 1 'Right hand' channel 1: 9 notes, one at a time" in err
    assert "track 2 'Left hand' channel 2: 4 notes, chords" in err and "--track" in err
    rc, out, err = run("design", "sequence", "--midi", str(p), "--track", "1", "--json")
    assert rc == 0, err
    assert json.loads(out)["sequence"] == ["E5", "D#5", "E5", "D#5", "E5", "B4", "D5", "C5",
                                           "A4"]
    rc, out, _ = run("design", "sequence", "--midi", str(p), "--channel", "1", "--json")
    assert rc == 0 and json.loads(out)["sequence"][0] == "E5"
    rc, _, err = run("design", "sequence", "--midi", str(p), "--track", "2")
    assert rc == 2 and "polyphonic" in err and "voices" not in err  # the voice was picked
    rc, _, err = run("design", "sequence", "--midi", str(p), "--track", "7")
    assert rc == 2 and "no track 7: the file has tracks 0-2" in err
    rc, _, err = run("design", "sequence", "--notes", "A4 B4", "--track", "1")
    assert rc == 2 and "pick a voice of a --midi file" in err


@pytest.mark.parametrize("command", [["demo", "--out", "D"], ["run", "piano", "--out", "p.h5",
                                                                "--yes"]])
def test_demo_and_run_piano_pick_a_midi_voice_too(tmp_path, command):
    """The same --track and --channel as `design sequence`: a file with several voices and
    none picked is refused, listing them, before anything is designed, built or played."""
    import mido

    mid = mido.MidiFile(type=1)
    for channel, notes in ((0, (67, 69, 67, 71)), (1, (43, 43))):
        tr = mido.MidiTrack()
        for n in notes:
            tr += [mido.Message("note_on", note=n, velocity=64, time=0, channel=channel),
                   mido.Message("note_off", note=n, velocity=0, time=480, channel=channel)]
        mid.tracks.append(tr)
    mid.save(tmp_path / "two.mid")
    p = subprocess.run([sys.executable, "-m", "snapbench.cli", *command, "--midi", "two.mid"],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert p.returncode == 2 and "2 voices" in p.stderr and "--track" in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert sorted(x.name for x in tmp_path.iterdir()) == ["two.mid"]
    p = subprocess.run([sys.executable, "-m", "snapbench.cli", *command, "--midi", "two.mid",
                        "--track", "9"], capture_output=True, text=True, timeout=120,
                       cwd=tmp_path)
    assert p.returncode == 2 and "no track 9: the file has tracks 0-1" in p.stderr
