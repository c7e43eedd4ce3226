"""`snapbench demo`: the closed loop, from a melody to a verified performance, with the yield
of the design under manufacturing scatter (docs/closed-loop.md)."""

from __future__ import annotations

import json
import sys

import click

from ..errors import InputError, read_number
from .common import (CALIBRATION, EXIT_NO_SOLUTION, JSON, RO, STUDY, BadInput, cli, length_mm,
                     midi_voice, pressure_kpa, read_melody)

def _percent(text: str, name: str) -> float:
    t = (text or "").strip()
    try:
        v = read_number(t[:-1], name) / 100 if t.endswith("%") else read_number(t, name)
    except InputError:
        v = float("nan")
    if not 0 <= v < 1:
        raise BadInput(f"{name} {text!r}: give a share such as 5% or 0.05")
    return v


@cli.command("demo", short_help="The closed loop: melody, design, build, characterise, play.")
@click.option("--melody", default=None, help="A built-in melody (default ode-to-joy).")
@click.option("--notes", "notes_text", default=None, help='The melody as notes, "B4 B4 C5".')
@click.option("--midi", default=None, type=click.Path(dir_okay=False),
              help="A monophonic MIDI file.")
@midi_voice
@click.option("--material", default="pdms", show_default=True,
              type=click.Choice(["pdms", "dragon-skin-30"]), help="Actuator material (sets G).")
@RO
@click.option("--placement", default="robust", show_default=True,
              type=click.Choice(["robust", "rules"]),
              help="Thresholds placed to maximise the yield, or by the paper's rules (S8).")
@click.option("--g-scatter", "g_text", default="5%", show_default=True,
              help="Standard deviation of each casting's G (PDMS mixing and curing, S2.2).")
@click.option("--machining", "mach_text", default="10um", show_default=True,
              help="The mould's machining accuracy (S2.1, S4.2).")
@click.option("--alignment", "align_text", default="10um", show_default=True,
              help="The largest offset of the mould halves (alignment pins, S2.1).")
@click.option("--nominal", is_flag=True,
              help="Build the demo's actuators exactly as designed (the yield keeps the scatter).")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(0, 2**32 - 1),
              help="Seed of the build's scatter (the yield's builds use seed + 1).")
@click.option("--yield", "builds", default=1000, show_default=True,
              type=click.IntRange(0, 1_000_000),
              help="Builds of each placement in the yield Monte Carlo (0: none).")
@click.option("--workers", default=2, show_default=True, type=click.IntRange(1, 256),
              help="Local processes for the Monte Carlo (small runs stay in this process).")
@click.option("--scheduler", default=None,
              help="A dask.distributed scheduler (tcp://HOST:PORT) for the Monte Carlo.")
@click.option("--play-gap", "play_text", default="0.5kPa", show_default=True,
              help="Least separation of two measured thresholds the valve can play between.")
@click.option("--supply", "supply_text", default="60kPa", show_default=True,
              help="Highest pressure the supply delivers.")
@click.option("--pv-cycles", default=3, show_default=True, type=click.IntRange(1, 100),
              help="PV cycles characterising each built actuator.")
@click.option("--step", "step_s", default=0.25, show_default=True,
              type=click.FloatRange(0.02, 60), help="Time each signal step is held, s.")
@click.option("--out", "folder", required=True, type=click.Path(file_okay=False),
              help="Folder for the run files, figures, MIDI and report.html (created).")
@click.option("--overwrite", is_flag=True, help="Replace an earlier demo in --out.")
@click.option("--world", "world_name", default="chart", show_default=True,
              type=click.Choice(["chart", "paper", "paper-sharp"]),
              help="What the simulated actuators really do (docs/calibration.md): the chart, or "
                   "a world where the model is wrong.")
@click.option("--rounds", default=None, type=click.IntRange(1, 5),
              help="Design-build-measure rounds, each designed on the chart calibrated by the "
                   "rounds before it [default: 1 in the chart's world, else 2].")
@CALIBRATION
@JSON
@STUDY
def demo(melody, notes_text, midi, track, channel, material, ro_text, placement, g_text, mach_text,
         align_text, nominal, seed, builds, workers, scheduler, play_text, supply_text,
         pv_cycles, step_s, folder, overwrite, world_name, rounds, calibration, as_json, study):
    """The paper's chain on the simulated rig, end to end (S8, docs/closed-loop.md):

    \b
    1. threshold orderings that play the melody (S7, as `design sequence`);
    2. thresholds and geometries from the selection chart (S6): --placement robust maximises
       the yield under the tolerances, rules keeps S8's 1.8 kPa gap and sensitivity limits;
    3. "manufacture": each actuator's G and geometry drawn with the tolerances (--g-scatter,
       --machining, --alignment; --nominal for none), its thresholds and volumes read off the
       chart at the geometry it really has;
    4. a PV characterisation of every actuator on the simulated rig (S3.2, as `run pv`);
    5. the measured orderings checked, the signal planned and played (as `run piano`);
    6. the yield: --yield builds of both placements on the same draws, the share that plays
       the melody exactly, with a 95 % interval and the pairs that fail most.

    --world paper (or paper-sharp) builds the actuators from a world where the model is
    wrong; then by default the demo runs two rounds: the first designed on the model's
    chart, the second on the chart calibrated by the first round's characterisations
    (`design calibrate`, FOLDER/calibration-1.json), each built, measured and played; the
    earlier rounds' files go to FOLDER/round-K/, the last round's to FOLDER, and the report
    shows every round. --calibration designs the first round on a calibrated chart already.
    A round whose performance fails still calibrates the next.

    Writes FOLDER/report.html (one self-contained file: the chart with the designs, the
    Preisach plane, the measured PV curves, the performance against the melody, the yield,
    the MIDI) beside the run files and figures. A melody no orderings play stops after step
    1 with the witness; one whose thresholds cannot be placed in the supply's range stops
    after step 2, before anything is built or moves.

    Exit status: 0 the melody played exactly, 1 stopped or a note wrong, 2 bad input.
    """
    from ..design import closedloop as cl
    from ..loop import ClosedLoop, Stopped

    if melody is None and notes_text is None and midi is None:
        melody = "ode-to-joy"
    notes = read_melody(melody, notes_text, midi, track, channel)
    tol = cl.Tolerances(_percent(g_text, "--g-scatter"),
                        length_mm(mach_text, "--machining", positive=False),
                        length_mm(align_text, "--alignment", positive=False),
                        cl.MEAS_SIGMA_KPA)
    for opt, text, v, top in (("--g-scatter", g_text, tol.g_sigma, 0.3),
                              ("--machining", mach_text, tol.machining_mm, 1.0),
                              ("--alignment", align_text, tol.alignment_mm, 1.0)):
        if not 0 <= v < top:  # 30 % of G leaves G's sign to chance; 1 mm is not a mould
            raise BadInput(f"{opt} {text!r}: from 0 to below {top:g}"
                           + (" (a share of G)" if opt == "--g-scatter" else " mm"))
    play_gap = pressure_kpa(play_text, "--play-gap", positive=True)
    supply = pressure_kpa(supply_text, "--supply", positive=True)
    ro = length_mm(ro_text, "--ro")
    if scheduler and not scheduler.startswith(("tcp://", "tls://")):
        raise BadInput(f"--scheduler {scheduler!r}: give an address such as tcp://HOST:8786")
    loop = ClosedLoop(notes, folder, material=material, ro_mm=ro, placement=placement, tol=tol,
                      nominal=nominal, seed=seed, builds=builds, workers=workers,
                      scheduler=scheduler, play_gap_kpa=play_gap, supply_kpa=supply,
                      pv_cycles=pv_cycles, step_s=step_s, overwrite=overwrite,
                      world=world_name, calibration=calibration, study=study,
                      say=lambda s: click.echo(s, err=True))
    try:
        doc = loop.run(rounds)
    except Stopped as e:
        if as_json:
            click.echo(json.dumps(e.doc))
        sys.exit(EXIT_NO_SOLUTION)
    if as_json:
        click.echo(json.dumps(doc))
    else:
        _show(doc)
    if not doc["correct"]:
        sys.exit(EXIT_NO_SOLUTION)


def _show(doc: dict) -> None:
    n = len(doc["intended"])
    if len(doc.get("rounds", [])) > 1:
        for r in doc["rounds"]:
            y = r.get("yield")
            click.echo(f"round {r['round']} ({'calibrated' if r['calibrated'] else 'model chart'}"
                       f"): {'played exactly' if r['correct'] else 'did not play'}"
                       + (f"; yield {100 * y[0]:.1f} % [{100 * y[1]:.1f}, {100 * y[2]:.1f}]"
                          if y else ""))
    click.echo(f"{'played' if doc['correct'] else 'did not play'} {n} notes"
               + (" exactly" if doc["correct"] else f" ({len(doc['played'])} sounded)")
               + f"; {doc['placement']} placement, {doc['material']}")
    for a in doc.get("actuators", []):
        click.echo(f"  {a['name']:4} theta {a['theta_deg']:5.2f} deg  t_s/r_o "
                   f"{a['ts_over_ro']:.4f}  measured p_max {a['p_max_kpa_measured']:6.2f}  "
                   f"p_min {a['p_min_kpa_measured']:5.2f} kPa")
    for k, (p, lo, hi) in doc.get("yield", {}).items():
        click.echo(f"yield ({k}): {100 * p:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]")
    click.echo(f"report: {doc['report']}")
