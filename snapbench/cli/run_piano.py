"""`snapbench run piano`: a melody on the piano demonstrator (S7.4, S8, Fig. 4)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from ..errors import InputError, read_number
from .common import (EXIT_NO_SOLUTION, SHOW, BadInput, midi_voice, read_melody, run, show_files,
                     shown_plainly)
from ..protocols.preparation import (characterise_sim, export_midi, piano_params, plan,
                                     threshold_row)
from .running import execute, run_options

# the simulated piano: thresholds (p_max, p_min, kPa) in the Table S5 orderings (s_max G4 A4 D4
# B4 C5 D5, s_min D4 G4 A4 B4 C5 D5), 1.8 kPa or more apart, inside the valve's 0-60 kPa. The
# p_max are `design actuators --melody ode-to-joy`'s in PDMS; its p_min are lifted, since that
# design's D4 (p_min 0.00 kPa) could only be reset with a vacuum (the valve makes 0-60 kPa)
SIM_PIANO = "G4=9.0/3.6 A4=12.0/5.6 D4=16.8/1.5 B4=20.8/7.6 C5=29.2/9.6 D5=32.6/11.6"
PV_VOLUME_UL = 600.0  # the piano's stiffer actuators stay below the 60 kPa ceiling


def parse_piano(spec: str) -> dict[str, tuple[float, float]]:
    """``"G4=9.0/3.6 A4=12/5.6"`` -> {note: (p_max, p_min)} in kPa."""
    import re

    out = {}
    for tok in spec.replace(",", " ").split():
        m = re.fullmatch(r"([A-Ga-g][#b]?-?\d+)=([0-9.]+)/(-?[0-9.]+)(?:kPa)?", tok)
        if not m:
            raise BadInput(f"--sim-piano item {tok!r}: expected NOTE=PMAX/PMIN in kPa, e.g. "
                           "G4=9.0/3.6")
        try:
            pmax, pmin = (read_number(m.group(k), f"--sim-piano item {tok!r}", example="G4=9.0/3.6")
                          for k in (2, 3))
        except InputError as e:
            raise BadInput(str(e)) from None
        if not pmax > pmin:
            raise BadInput(f"--sim-piano {tok!r}: p_max must exceed p_min")
        out[m.group(1)] = (pmax, pmin)
    if not out:
        raise BadInput("--sim-piano is empty")
    return out


def _thresholds_file(path: str) -> dict:
    from ..errors import read_text

    try:
        data = json.loads(read_text(path, "thresholds (JSON)", limit=1 << 20))
    except ValueError as e:
        raise BadInput(f"--thresholds {path}: not JSON ({e})") from None
    if not isinstance(data, dict) or not data:
        raise BadInput(f"--thresholds {path}: expected {{\"G4\": {{\"p_max_kpa\": 9.0, "
                       "\"p_min_kpa\": 3.6}, ...}")
    out = {}
    for note, v in data.items():
        try:
            row = {k: float(v[k]) for k in ("p_max_kpa", "p_min_kpa")}
            for k in ("p_max_std_kpa", "p_min_std_kpa"):
                row[k] = float(v.get(k, 0.0))
        except (TypeError, KeyError, ValueError):
            raise BadInput(f"--thresholds {path}: {note!r} needs numbers p_max_kpa and "
                           "p_min_kpa (and optionally p_max_std_kpa, p_min_std_kpa)") from None
        if not all(abs(x) < 1e4 for x in row.values()):
            raise BadInput(f"--thresholds {path}: {note!r} has impossible pressures")
        out[str(note)] = {**row, "source": str(path)}
    return out


def _thresholds_of_runs(items) -> tuple[dict, dict]:
    """(thresholds, actuator records) of the notes' PV run files."""
    from ..protocols.runner import analyze_run
    from ..records import runfile

    out, records = {}, {}
    for item in items:
        note, sep, path = item.partition("=")
        if not sep or not note or not path:
            raise BadInput(f"--pv {item!r}: expected NOTE=RUN.h5")
        res = analyze_run(path)
        out[note] = threshold_row(res, path)
        records[note] = _record_of(runfile.read(path))
    return out, records


def _record_of(run) -> dict:
    """A run file's actuator record (unknown where it has none)."""
    from ..records.actuators import Actuator

    try:
        meta = json.loads(run.attrs.get("actuator", "{}"))
    except ValueError:
        meta = {}
    return Actuator.from_json(meta).to_json()


def note_actuators(specs) -> dict:
    """``--actuator NOTE:SPEC`` items -> {note: actuator record}; BadInput, one line."""
    from ..records.actuators import MetadataError, parse

    out = {}
    for item in specs:
        note, sep, spec = item.partition(":")
        if not sep or not note or not spec:
            raise BadInput(f"--actuator {item!r}: a performance takes one per note, "
                           "NOTE:\"id=... theta=...\"")
        if note in out:
            raise BadInput(f"--actuator: {note} given twice")
        try:
            out[note] = parse(spec.strip().strip("\"'"), f"--actuator {note}").to_json()
        except MetadataError as e:
            raise BadInput(str(e)) from None
    return out


def sim_models(piano: dict) -> dict:
    """The simulated piano's actuators: ``{note: (p_max, p_min)}`` (kPa) -> {note: (the
    simulated actuator's keys, PV run volume in µL)}."""
    return {n: ({"p_max": pmax, "p_min": pmin}, PV_VOLUME_UL) for n, (pmax, pmin) in piano.items()}


def show_piano(res: dict | None, as_json: bool, path) -> None:
    if shown_plainly(res, as_json, path):
        return
    n = len(res["intended"])
    verdict = ("every note correct" if res["correct"] else
               f"differs from note {(res['first_wrong_note'] or 0) + 1}")
    click.echo(f"{len(res['played'])} of {n} notes played, {verdict}")
    click.echo(f"s_max {' < '.join(res['s_max'])}; s_min {' < '.join(res['s_min'])}; "
               f"{res['steps']} steps of {res['step_s']:g} s")
    ioi = res["inter_onset_s"]
    if ioi:
        click.echo(f"inter-onset {min(ioi):.3f} to {max(ioi):.3f} s; the slowest snap came "
                   f"{res['min_interval_s']:.3f} s after its step (the shortest step)")
    show_files(path)


@run.command("piano", short_help="Play a melody on the piano demonstrator (S7.4, S8, Fig. 4).")
@run_options(notes_option="--operator-notes")
@click.option("--melody", default=None, help="A built-in melody (ode-to-joy).")
@click.option("--notes", "notes_text", default=None,
              help='The melody as notes, e.g. "B4 B4 C5 D5".')
@click.option("--midi", default=None, type=click.Path(dir_okay=False),
              help="A monophonic MIDI file.")
@midi_voice
@click.option("--thresholds", "thresholds_file", default=None, type=click.Path(dir_okay=False),
              help="Measured thresholds per note (JSON: note -> p_max_kpa, p_min_kpa, "
                   "p_max_std_kpa, p_min_std_kpa).")
@click.option("--pv", "pv_runs", multiple=True, metavar="NOTE=RUN.h5",
              help="A note's thresholds from its PV run file (repeatable).")
@click.option("--step", "step_s", default=0.25, show_default=True,
              type=click.FloatRange(0.02, 60), help="Time each signal step is held, s.")
@click.option("--gap", "gap_kpa", default=1.8, show_default=True,
              type=click.FloatRange(min=0, min_open=True),
              help="Least separation of two thresholds of one kind, kPa (S8: 1.8).")
@click.option("--sim-piano", "sim_piano", default=SIM_PIANO, show_default=True,
              help="Simulated piano: NOTE=PMAX/PMIN in kPa per actuator (sim rig only).")
@click.option("--pv-cycles", default=3, show_default=True, type=click.IntRange(1, 100),
              help="PV cycles characterising each simulated actuator first.")
def run_piano_cmd(melody, notes_text, midi, track, channel, thresholds_file, pv_runs, step_s, gap_kpa,
                  sim_piano, pv_cycles, **common):
    """Play a melody (S7.4, S8): thresholds from --thresholds or --pv runs (on the simulated
    rig, each actuator is first characterised by the PV protocol, one run file each beside
    --out); the measured orderings must play the melody and every level must sit between the
    thresholds with margins max(gap/2, 3 sigma) inside the valve's range, or the performance
    is refused (exit 1) before the valve moves. Then the valve plays the signal on the shared
    line while the supply pressure and the key contacts are recorded.

    Prints the notes played against the melody, the inter-onset intervals and the shortest
    step the valve allows; writes RUN.mid (the performance, to listen to); `snapbench figure`
    draws Fig. 4F.

    Exit status: 0 every note right, 1 refused, stopped, or a note wrong, 2 bad input.
    """
    from ..design.performance import Refused
    from ..instruments.config import load

    notes = read_melody(melody, notes_text, midi, track, channel)
    if common.get("resume_file"):
        raise BadInput("a performance is not resumed: play it again with --out")
    out = common.get("out")
    if not out:
        raise BadInput("give --out RUN.h5")
    import os

    if os.path.exists(out) and not common["overwrite"]:
        raise BadInput(f"{out} exists: choose another name or pass --overwrite")
    cfg = load(common["rig_file"])
    piano = parse_piano(sim_piano)
    records = note_actuators(common.pop("actuators", ()))
    unknown = sorted(set(records) - set(notes))
    if unknown:
        raise BadInput(f"--actuator for {', '.join(unknown)}: not a note of the melody")
    if common.get("world"):
        raise BadInput("--world builds one actuator from its geometry: characterise each note "
                       "with `run pv --world ... --actuator ...` and play with --pv")
    line = None
    if thresholds_file:
        th = _thresholds_file(thresholds_file)
    elif pv_runs:
        th, from_runs = _thresholds_of_runs(pv_runs)
        records = {**from_runs, **records}
    elif cfg.simulated:
        from .common import writable_file

        writable_file(out, "--out", (".h5", ".hdf5"))
        th, line = characterise_sim(cfg, sim_models(piano), out, pv_cycles, common["yes"],
                                    common["overwrite"], actuators=records,
                                    say=lambda line: click.echo(line, err=True))
    else:
        raise BadInput("the actuators' thresholds are needed: --thresholds FILE.json or "
                       "--pv NOTE=RUN.h5 for each")
    try:
        sig, levels, s_max, s_min = plan(notes, th, gap_kpa, cfg.valve.max_kpa)
    except Refused as e:
        click.echo(f"refused: {e}; the valve has not moved", err=True)
        sys.exit(EXIT_NO_SOLUTION)

    def params(cfg):
        return piano_params(notes, th, sig, levels, s_max, s_min, step_s, gap_kpa)

    def with_line(cfg, options, simulated, meta):
        if line is None:
            raise BadInput("a simulated performance needs the simulated piano: leave out "
                           "--thresholds and --pv on the simulated rig")
        return {**options, "line_actuators": line}, {**simulated, "piano": piano}, meta

    result = {}

    def show(res, as_json, path):
        result["res"] = res
        show_piano(res, as_json, path)
        if res is not None:
            _export_midi(path)

    execute("piano", params, show, sim_extra=with_line,
            meta_extra={"id": "piano", "notes": records}, **common)
    res = result.get("res")
    if res is not None and not res["correct"]:
        click.echo(f"the performance differs from the melody from note "
                   f"{(res['first_wrong_note'] or 0) + 1}", err=True)
        sys.exit(EXIT_NO_SOLUTION)


def _export_midi(path) -> Path:
    mid, n = export_midi(path)
    click.echo(f"MIDI: {mid} ({n} notes)")
    return mid


SHOW["piano"] = show_piano
