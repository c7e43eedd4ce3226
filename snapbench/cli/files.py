"""`snapbench import | analyze`: run files, CSVs and simulation JSON, analysed offline."""

from __future__ import annotations

import json
import os

import click

from .common import SHOW, BadInput, JSON, cli, print_analysis, writable_file


@cli.command("import", short_help="A CSV or simulation JSON as a run file, analysed.")
@click.argument("path", type=click.Path(dir_okay=False))
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="Run file to write.")
@click.option("--overwrite", is_flag=True, help="Replace an existing run file.")
def import_cmd(path, out, overwrite):
    """Turn a CSV (units in the header) or a simulation JSON into a run file, then analyse it."""
    from ..analysis.importers import ImportError_, import_record, load_record
    from ..analysis.thresholds import AnalysisError
    from ..records.runfile import RunFileError

    writable_file(out, "--out", (".h5", ".hdf5"))
    if os.path.exists(out) and not overwrite:
        raise BadInput(f"{out} exists: choose another name or pass --overwrite")
    try:
        rec = load_record(path)
        import_record(out, rec, source=str(path))
        from ..protocols.runner import analyze_run
        from ..records.runfile import write_analysis

        res = analyze_run(out)
        write_analysis(out, res)
    except (ImportError_, AnalysisError, RunFileError) as e:
        raise BadInput(str(e)) from None
    if rec.get("note"):
        click.echo(f"note: {rec['note']}", err=True)
    click.echo(f"imported {len(rec['volume_ul'])} samples from {path} into {out}")
    print_analysis(res, False, out)


@cli.command("analyze", short_help="Thresholds of run files, CSVs or simulation JSON (S5).")
@click.argument("paths", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("--events", is_flag=True, help="Add every snap event of every stroke.")
@click.option("--salvage", is_flag=True,
              help="Analyse what can be trusted of a damaged run file (refused otherwise).")
@JSON
def analyze_cmd(paths, events, salvage, as_json):
    """Thresholds of run files (.h5), CSVs or simulation JSON (S5), in kPa and µL.

    With several files (e.g. five actuators of one geometry, Fig. 2A), each is analysed and
    "over_actuators" gives the mean and the standard deviation across them.
    """
    from ..analysis.cycles import over_actuators
    from ..analysis.importers import ImportError_, load_record, record_of_run
    from ..analysis.slope import initial_slope
    from ..analysis.thresholds import AnalysisError, analyze
    from ..records.runfile import RunFileError

    runs = [_run_of(p) for p in paths]
    other = [(p, r) for p, r in zip(paths, runs)
             if r is not None and r.attrs.get("protocol") not in ("pv", "import")]
    if other:
        if len(paths) > 1:
            raise BadInput(f"{other[0][0]} is a {other[0][1].attrs.get('protocol')} run: "
                           "analyse it on its own")
        _analyze_protocol(paths[0], other[0][1], salvage, as_json)
        return
    results = []
    for path, run in zip(paths, runs):
        _say_if_unfinished(path, run)
        try:
            rec = (load_record(path, salvage=salvage) if run is None
                   else record_of_run(run, path, salvage=salvage))
            if rec.get("note"):
                click.echo(f"note: {rec['note']}", err=True)
            res = analyze(rec["volume_ul"], rec["p_kpa"], rec.get("t_s"), events=events,
                          allvd=rec.get("allvd"), allie=rec.get("allie"), y=rec.get("y"))
            res["initial_slope"] = initial_slope(rec["volume_ul"], rec["p_kpa"],
                                                 p_max_kpa=res["p_max_kpa"])
            if "dropped_rows" in rec:
                res["dropped_rows"] = rec["dropped_rows"]
            if run is not None:
                g = g_from_slope(run, res["initial_slope"])
                if g is not None:
                    res["g_from_slope"] = g
            results.append(res)
        except (ImportError_, AnalysisError, RunFileError) as e:
            raise BadInput(str(e)) from None
    if len(results) == 1:
        if as_json:
            click.echo(json.dumps(results[0]))
        else:
            _say_actuator(runs[0])
            print_analysis(results[0], False, paths[0])
            g = results[0].get("g_from_slope")
            if g is not None:
                click.echo(f"G from the initial slope: {g['g_kpa']:.1f} ± {g['sd_kpa']:.1f} kPa "
                           f"(the chart's r_o³/G dp/dV at this geometry: {g['slope0']:.4f})")
        return
    summary = over_actuators(results)
    if as_json:
        click.echo(json.dumps({"files": [{"path": p, **r} for p, r in zip(paths, results)],
                               "over_actuators": summary}))
        return
    for p, r, run in zip(paths, results, runs):
        who = f" ({_actuator_text(run)})" if run is not None else ""
        click.echo(f"{p}: p_max {r['p_max_kpa']:.3f} kPa, p_min {r['p_min_kpa']:.3f} kPa{who}")
    click.echo(f"over {len(results)} actuators: p_max {summary['p_max_kpa']:.3f} ± "
               f"{summary['p_max_std_kpa']:.3f} kPa, p_min {summary['p_min_kpa']:.3f} ± "
               f"{summary['p_min_std_kpa']:.3f} kPa")



def g_from_slope(run, slope: dict | None) -> dict | None:
    """A PV run's G (kPa) from its initial slope and the chart's at its actuator's geometry:
    ``{"g_kpa", "sd_kpa", "slope0"}``, or None without a geometry on the chart."""
    from ..analysis.slope import shear_modulus
    from ..design.chart import Chart
    from ..records.actuators import Actuator

    try:
        act = Actuator.from_json(json.loads(run.attrs.get("actuator", "{}")))
    except ValueError:
        return None
    if slope is None or not act.on_chart:
        return None
    slope0 = float(Chart.load().value("slope0", act.theta_s_deg, act.ts_over_ro))
    if not slope0 > 0:
        return None  # outside the chart's region
    g, sd = shear_modulus(slope, slope0, act.r_o_mm)
    return {"g_kpa": g, "sd_kpa": sd, "slope0": slope0}


def _actuator_text(run) -> str:
    from ..records.actuators import described

    who = run.attrs.get("operator")
    return (f"actuator {described(run.attrs.get('actuator', '{}'))}"
            + (f"; operator {who}" if who and who != "unknown" else ""))


def _say_actuator(run) -> None:
    """The run file's actuator (and operator), a line before its analysis."""
    if run is not None:
        click.echo(_actuator_text(run))


def _say_if_unfinished(path: str, run) -> None:
    """A run that has not finished is analysed as far as it goes, and said to be unfinished
    (on stderr: --json output stays one object)."""
    if run is None or run.finished:
        return
    from ..records.runfile import LockFile

    why = {"running": ("still being written" if LockFile(path).held_by_live_process()
                       else "its writer stopped without closing it (a crash): resume it"),
           "aborted": "it was stopped before its end", "crashed": "it crashed"}
    click.echo(f"note: {path} is unfinished ({run.status}: {why.get(run.status, run.status)}); "
               "the analysis covers what it holds so far", err=True)


def _run_of(path: str):
    """A run file (.h5), read once; None for other files (their readers take the path)."""
    from ..records.runfile import RunFileError, read

    if not path.lower().endswith((".h5", ".hdf5")) or not os.path.exists(path):
        return None
    try:
        return read(path)
    except RunFileError as e:
        raise BadInput(str(e)) from None


def _analyze_protocol(path: str, run, salvage: bool, as_json: bool) -> None:
    from ..analysis.thresholds import AnalysisError
    from ..protocols import registry

    kind = run.attrs.get("protocol")
    _say_if_unfinished(path, run)
    try:
        proto = registry.get(kind)
        if run.damage and not salvage:
            raise BadInput(f"{path}: damaged ({run.damage}); --salvage analyses the part that "
                           "can be trusted")
        if run.damage:
            click.echo(f"note: {path} is damaged: {run.damage}; analysed what can be trusted",
                       err=True)
        res = proto.analyze(run)
    except AnalysisError as e:
        raise BadInput(f"{path}: {e}") from None
    if not as_json:
        _say_actuator(run)
    SHOW.get(kind, _show_json)(res, as_json, path)


def _show_json(res, as_json, path) -> None:
    click.echo(json.dumps(res))


@cli.command("figure", short_help="The paper's figure for a run file (any kind).")
@click.argument("path", type=click.Path(dir_okay=False))
@click.option("--out", required=True, type=click.Path(dir_okay=False),
              help="Figure to write (.png or .svg).")
@click.option("--salvage", is_flag=True,
              help="Draw what can be trusted of a damaged run file (refused otherwise).")
def figure_cmd(path, out, salvage):
    """Draw the figure that fits the run's kind: a PV curve (Fig. 2A) for PV runs and imports,
    Fig. S6 for a flow-rate sweep, Fig. S7 for a load test, Fig. 2B for a fatigue campaign,
    Fig. 4F for a piano performance. The analysis is made afresh from the record."""
    from ..analysis.thresholds import AnalysisError
    from ..protocols import registry
    from ..records.runfile import RunFileError, read

    writable_file(out, "--out", (".png", ".svg"))
    if not os.path.exists(path):
        raise BadInput(f"{path}: no such run file")
    try:
        run = read(path)
        kind = run.attrs.get("protocol")
        proto = registry.get("pv" if kind == "import" else kind)
        if run.damage and not salvage:
            raise BadInput(f"{path}: damaged ({run.damage}); --salvage draws the part that can "
                           "be trusted")
        res = proto.analyze(run)
        proto.figure(run, res, out)
    except RunFileError as e:  # it names the file already
        raise BadInput(str(e)) from None
    except AnalysisError as e:
        raise BadInput(f"{path}: {e}") from None
    click.echo(f"{proto.title} -> {out}")
