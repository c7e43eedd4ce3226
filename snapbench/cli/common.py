"""What every command module shares: the root group, exit codes, options, parsers of
quantities with units, and checks made before any work."""

from __future__ import annotations

import json
import os

import click

from .. import __version__
from ..errors import InputError, read_number

EXIT_NO_SOLUTION = 1
EXIT_BAD_INPUT = 2


# protocol name -> show(result, as_json, path): how `run KIND` and `analyze` print an analysis
SHOW: dict = {}


class BadInput(click.ClickException):
    """Bad input: one clear line on stderr and exit status 2."""

    exit_code = EXIT_BAD_INPUT

    def show(self, file=None) -> None:
        click.echo(f"error: {self.format_message()}", err=True)


# options several commands share
JSON = click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
STUDY = click.option("--study", type=click.Path(dir_okay=False),
                      help="Study dataset JSON (default: the shipped design/data one).")
RO = click.option("--ro", "ro_text", default="10mm", show_default=True, help="Radius r_o.")
CATALOG = click.option("--catalog", "catalog", default="catalog.sqlite", show_default=True,
                       type=click.Path(dir_okay=False),
                       help="The run catalog (SQLite; keep it on a local disk).")
CALIBRATION = click.option("--calibration", type=click.Path(dir_okay=False), default=None,
                           help="A calibrated chart (`design calibrate --out CAL.json`): p_max "
                                "and p_min corrected by measured actuators, with their "
                                "uncertainty.")


def midi_voice(fn):
    """--track and --channel: the voice of a MIDI file with several (a piano score's melody)."""
    fn = click.option("--channel", type=click.IntRange(1, 16), default=None,
                      help="The MIDI channel of the melody (1-16), with --midi.")(fn)
    return click.option("--track", type=click.IntRange(min=0), default=None,
                        help="The MIDI track of the melody (0 = the file's first), with "
                             "--midi; a file with several voices lists them.")(fn)


def read_melody(melody, notes, midi, track=None, channel=None) -> list[str]:
    """The melody of exactly one of --melody NAME, --notes TEXT, --midi FILE (with its
    --track and --channel). An option given empty is given: refused as empty, not taken for
    its absence."""
    from ..design.sequence import melodies

    given = [x for x in (melody, notes, midi) if x is not None]
    if len(given) != 1:
        raise BadInput("give the melody once: --melody NAME, --notes \"B4 B4 C5 ...\" or "
                       "--midi FILE.mid")
    if midi is None and (track is not None or channel is not None):
        raise BadInput("--track and --channel pick a voice of a --midi file")
    if melody is not None:
        return melodies.builtin(melody)
    if notes is not None:
        return melodies.parse_notes(notes)
    return melodies.read_midi(midi, track=track, channel=channel)


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, prog_name="snapbench")
def cli() -> None:
    """snapbench: design, characterise and play soft inflatable conical-shell actuators.

    Run any command with --help for its options.
    """



def quantity(text: str, name: str, units: dict, default: str, example: str) -> float:
    """A number with an optional unit from ``units`` (factors to the default unit)."""
    from ..units import quantity as read

    try:
        return read(text, name, units, default, example)
    except InputError as e:
        raise BadInput(str(e)) from None


def pressure_kpa(text: str, name: str, *, positive: bool = False) -> float:
    from ..units import PRESSURE_UNITS

    return checked(quantity(text, name, PRESSURE_UNITS, "kpa", "262kPa, 0.7MPa or 2bar"),
                    name, text, positive)


def length_mm(text: str, name: str, *, positive: bool = True) -> float:
    from ..units import LENGTH_UNITS

    return checked(quantity(text, name, LENGTH_UNITS, "mm", "10mm, 1cm or 0.01m"), name,
                    text, positive)


def checked(value: float, name: str, text: str, positive: bool) -> float:
    if value in (float("inf"), float("-inf")):
        raise BadInput(f"{name} {text!r}: give a finite value")
    if positive and not value > 0:
        raise BadInput(f"{name} {text!r}: must be greater than zero")
    return value



@cli.group(short_help="Sequences and signals (S7), shell model, chart and inverse design (S4-S6, S8).")
def design() -> None:
    """Design tools: sequence orderings and signals (S7), statistics (S7.5)."""


@cli.group()
def run() -> None:
    """Run a protocol on a rig (the simulated one by default)."""


def writable_file(path: str, option: str, suffixes: tuple[str, ...] = ()) -> None:
    """Fail before the work: the folder must exist and be writable, the suffix known."""
    folder = os.path.dirname(os.path.abspath(path))
    if suffixes and not path.lower().endswith(suffixes):
        raise BadInput(f"{option} {path}: give a {' or '.join(suffixes)} file")
    if os.path.isdir(path):
        raise BadInput(f"{option} {path}: is a folder; give a file name")
    if not os.path.isdir(folder):
        raise BadInput(f"{option} {path}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise BadInput(f"{option} {path}: the folder {folder} is not writable")


def print_analysis(res: dict | None, as_json: bool, path) -> None:
    if res is None:
        click.echo(f"run ended without analysis: {path}")
        return
    if as_json:
        click.echo(json.dumps({k: v for k, v in res.items() if k != "curve"}))
        return
    iso = res["isochoric"]

    def fmt(x, unit, nd=2):
        return "n/a" if x is None else f"{x:.{nd}f} {unit}"

    click.echo(f"p_max = {fmt(res['p_max_kpa'], 'kPa', 3)} ± {fmt(res['p_max_std_kpa'], 'kPa', 3)}"
               f"   p_min = {fmt(res['p_min_kpa'], 'kPa', 3)} ± {fmt(res['p_min_std_kpa'], 'kPa', 3)}"
               f"   ({len(res['cycles'])} cycles)")
    click.echo(f"ΔV at p_max = {fmt(res['dv_pmax_ul'], 'µL', 1)}   ΔV at p_min = "
               f"{fmt(res['dv_pmin_ul'], 'µL', 1)}")
    click.echo(f"isochoric: ▶ {fmt(iso['v_inflation_ul'], 'µL', 1)} (Δp "
               f"{fmt(iso['dp_inflation_kpa'], 'kPa')}), ◀ {fmt(iso['v_deflation_ul'], 'µL', 1)} "
               f"(Δp {fmt(iso['dp_deflation_kpa'], 'kPa')})")
    click.echo(f"run file: {path}")
    click.echo(f"reanalyse: snapbench analyze {path} --json")


def parse_list(text: str, name: str, unit_hint: str) -> tuple[float, ...]:
    """``"16,30,50"`` -> (16.0, 30.0, 50.0); BadInput naming the item that is not a number."""
    items = [x.strip() for x in (text or "").replace(";", ",").split(",")]
    if not any(items):
        raise BadInput(f"{name} is empty: give comma-separated values, e.g. {unit_hint}")
    out = []
    for x in items:
        try:
            out.append(read_number(x, f"{name} {text!r}", example=unit_hint))
        except InputError as e:
            raise BadInput(str(e)) from None
    return tuple(out)


def num(x, nd: int = 3) -> str:
    """A number for a table, "n/a" for None."""
    return "n/a" if x is None else f"{x:.{nd}f}"


def shown_plainly(res: dict | None, as_json: bool, path) -> bool:
    """A report's first decision: no analysis (said so) or JSON (printed); True when done."""
    if res is None:
        click.echo(f"run ended without analysis: {path}")
        return True
    if as_json:
        click.echo(json.dumps(res))
        return True
    return False


def show_files(path) -> None:
    """The last lines of a run's report: where it is and how to draw it."""
    click.echo(f"run file: {path}")
    click.echo(f"figure: snapbench figure {path} --out FIG.png")
