"""What every `snapbench run KIND` shares: the rig and run-file options, the simulated
rig's set-up, and one way of running a protocol and saying how it ended."""

from __future__ import annotations

import os
import sys

import click

from ..instruments.base import InstrumentError

from ..protocols.preparation import actuator_record, sim_setup, with_stroke
from .common import EXIT_NO_SOLUTION, BadInput, writable_file

WORLD_HELP = ("Simulated rig: build the actuator from this world's truth at --actuator's "
              "geometry (chart, paper, paper-sharp; docs/calibration.md) instead of "
              "--sim-actuator's thresholds.")
ACTUATOR_HELP = ('The actuator under test, e.g. "id=D5-3 theta=46.3 ts=1.44mm ro=10mm '
                 'material=pdms batch=B2" (also ri=, G=701kPa, tags key=value); recorded in '
                 "the run file (docs/run-format.md). Without it: unknown.")


FAULT_HELP = ("Simulated fault to rehearse, NAME[=VALUE][@TIME] (repeatable): disconnect@T, "
               "daq-timeout@T, saturate@T, valve-stuck[=kPa]@T, leak=uL/s/kPa[@T], burst=kPa; "
               "T in the run's clock (s, min, h). A default PV run prepares for ~40 s, "
               "preconditions until ~380 s and measures until ~540 s (docs/instruments.md).")


def run_options(fn=None, *, notes_option: str = "--notes"):
    """The options of every protocol command (rig, simulated rig, run file, answers).
    ``notes_option``: the name of the operator-notes option (the piano's --notes is its
    melody)."""
    if fn is None:
        return lambda f: run_options(f, notes_option=notes_option)
    opts = [
        click.option("--rig", "rig_file", default="sim", show_default=True,
                     help="Rig config TOML, or 'sim' for the built-in simulated rig."),
        click.option("--sim-actuator", default=None,
                     help='Simulated actuator, e.g. "pmax=13.29kPa pmin=4.28kPa" (sim rig only).'),
        click.option("--sim-fault", "sim_faults", multiple=True, metavar="NAME[=VALUE][@TIME]",
                     help=FAULT_HELP),
        click.option("--out", type=click.Path(dir_okay=False), help="Run file (.h5) to write."),
        click.option("--resume", "resume_file", type=click.Path(dir_okay=False),
                     help="Continue a crashed or stopped run from its last checkpoint, in place."),
        click.option("--yes", is_flag=True, help="Confirm every operator prompt."),
        click.option("--answers", "answers_file", type=click.Path(dir_okay=False),
                     help="Scripted prompt answers (JSON or TOML: key = true)."),
        click.option(notes_option, "notes", default="",
                     help="Operator notes stored in the run file."),
        click.option("--actuator", "actuators", multiple=True, metavar="SPEC",
                     help=ACTUATOR_HELP),
        click.option("--operator", default=None, metavar="NAME",
                     help="Who ran it, stored in the run file (default: unknown)."),
        click.option("--world", type=click.Choice(["chart", "paper", "paper-sharp"]),
                     default=None, help=WORLD_HELP),
        click.option("--catalog", default=None, type=click.Path(dir_okay=False),
                     help="Index the run into this catalog when it ends (`snapbench runs`)."),
        click.option("--json", "as_json", is_flag=True, help="Print the analysis as JSON."),
        click.option("--overwrite", is_flag=True, help="Replace an existing run file."),
        click.option("--live", is_flag=True,
                     help="Show the run in the live window (pyqtgraph, its own process): the "
                          "curves as they form, the status, pause, resume and abort. Without "
                          "a display, says so and runs without it."),
    ]
    for o in reversed(opts):
        fn = o(fn)
    return fn


def execute(kind: str, params_of, show, *, rig_file, sim_actuator, sim_faults, out,
            resume_file, yes, answers_file, notes, as_json, overwrite, actuators=(),
            operator=None, world=None, catalog=None, live=False, sim_extra=None,
            meta_extra: dict | None = None) -> None:
    """Check everything, run protocol ``kind`` and report.

    ``params_of(cfg)`` builds the protocol's parameters (ValueError: bad input; a
    ``volume_ul`` of None: the simulated actuator's own stroke, or 800 µL);
    ``show(result, as_json, path)`` prints the analysis; ``sim_extra(cfg, options,
    simulated, actuator)`` may add to the simulated rig's options, the run's ``simulated``
    attribute and its ``actuator`` record; ``meta_extra`` is added to that record on any rig.
    """
    from ..instruments.config import load
    from ..protocols import registry
    from ..protocols.engine import Aborted, Answers
    from ..protocols.runner import run_protocol

    proto = registry.get(kind)
    if bool(out) == bool(resume_file):
        raise BadInput("give --out RUN.h5 for a new run or --resume RUN.h5, not both or neither")
    path = resume_file or out
    if out:
        writable_file(out, "--out", (".h5", ".hdf5"))
        if os.path.exists(out) and not overwrite:
            raise BadInput(f"{out} exists: choose another name, --resume it, or pass --overwrite")
    elif not os.path.exists(resume_file):
        raise BadInput(f"--resume {resume_file}: no such run file")
    from ..records.actuators import Actuator

    cfg = load(rig_file)
    meta = actuator_record(actuators)
    sim_options, simulated = sim_setup(cfg, sim_actuator, sim_faults, world=world,
                                       actuator=Actuator.from_json(meta))
    if sim_extra is not None and sim_options is not None:
        sim_options, simulated, meta = sim_extra(cfg, sim_options, simulated, meta)
    meta = {**meta, **(meta_extra or {})}
    answers = (Answers.from_file(answers_file, proto.prompts) if answers_file
               else Answers(yes=yes, ask=input))
    try:
        params = with_stroke(params_of(cfg), simulated)
        params.check()
    except ValueError as e:
        raise BadInput(str(e)) from None
    if catalog:
        from ..records.catalog import CatalogError, connect

        try:
            connect(catalog).close()  # a catalog that cannot be written is said before the run
        except CatalogError as e:
            raise BadInput(str(e)) from None
    link = None
    if live:
        from ..live.launch import start

        link = start(lambda line: click.echo(line, err=True))
    extra = {"sinks": [link], "controls": [link]} if link is not None else {}
    try:
        outcome = run_protocol(proto, path, cfg, params, answers=answers,
                               sim_options=sim_options, actuator_meta=meta,
                               simulated_meta=simulated, operator=operator, notes=notes,
                               resume=bool(resume_file),
                               say=lambda line: click.echo(line, err=True), **extra)
    except Aborted as e:
        click.echo(f"stopped: {e}; {safe_text(e)}; {kept(path, kind)}", err=True)
        sys.exit(EXIT_NO_SOLUTION)
    except InstrumentError as e:
        click.echo(f"fault: {e}; {safe_text(e)}; {kept(path, kind, resume=False)}", err=True)
        sys.exit(EXIT_NO_SOLUTION)
    except KeyboardInterrupt as e:
        click.echo(interrupted(path, e, kind), err=True)
        sys.exit(EXIT_NO_SOLUTION)
    finally:
        if link is not None:
            link.finish()
        if catalog and os.path.exists(path):
            _index(catalog, path)
    if outcome.already_finished:
        click.echo(f"{path}: the run is finished ({outcome.status}); nothing to resume",
                   err=True)
    show(outcome.analysis, as_json, outcome.path)


def _index(catalog: str, path) -> None:
    """The run into the catalog as it ended (finished, stopped or crashed alike)."""
    from ..records.catalog import CatalogError, index_file

    try:
        index_file(catalog, path)
    except CatalogError as e:
        click.echo(f"note: {path} was not indexed: {e}", err=True)


def kept(path, kind: str = "pv", *, resume: bool = True) -> str:
    """Where the data of a stopped run is, and how to go on; or that nothing was written."""
    if not os.path.exists(path):
        return "nothing was recorded"
    return (f"the data so far is in {path}"
            + (f" (continue with: snapbench run {kind} --resume {path})" if resume else ""))


def safe_text(e: BaseException) -> str:
    """The rig's state after a stop, as far as the engine could confirm it."""
    state = getattr(e, "safe_state", None)
    if state is None:
        return "the rig was not connected"  # nothing moved
    kpa = state.get("valve_kpa")
    if state.get("pump") != "stopped":
        return ("the link to the board is lost: its loss of power stops the pump and vents "
                "the valve, check both by hand")
    if kpa is not None and kpa > 2.0:
        return (f"pump stopped, but the valve still reads {kpa:.1f} kPa: shut the "
                "compressed-air supply by hand")
    return "rig left safe (pump stopped, valve vented)"


def interrupted(path, e: BaseException, kind: str = "pv") -> str:
    """What a Ctrl-C left behind, said as it is."""
    from ..records import runfile

    try:
        run = runfile.read(path)
    except runfile.RunFileError:
        return "aborted by the operator before the run started: nothing was recorded"
    if run.finished:
        return (f"aborted by the operator after the run ended: {path} is complete "
                f"({run.status}); analyse it with: snapbench analyze {path}")
    return (f"aborted by the operator: {safe_text(e)}; the data so far is in {path} "
            f"(continue with: snapbench run {kind} --resume {path})")
