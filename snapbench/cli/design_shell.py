"""`snapbench design simulate | study | chart | invert | actuators`: the shell model and what
is built on it (S4-S6, S8)."""

from __future__ import annotations

import json
import os
import sys
import time

import click

from ..design.shell.geometry import DEFAULT_MESH

from .common import (CALIBRATION, BadInput, JSON, RO, STUDY, checked, design, length_mm,
                     pressure_kpa, quantity, writable_file)


@design.command("simulate", short_help="One PV cycle of the axisymmetric shell model (S4).")
@click.option("--theta", "theta_deg", required=True, type=float, help="Cone angle theta_s (deg).")
@click.option("--ts-ratio", required=True, type=float, help="Shell thickness t_s / r_o.")
@RO
@click.option("--mesh", "n_thick", default=DEFAULT_MESH, show_default=True, type=click.IntRange(1, 16),
              help="Elements across the shell thickness (docs/shell-model.md: mesh study).")
@click.option("--g", "g_text", default="1kPa", show_default=True,
              help="Shear modulus G (pressures scale with it; p/G does not).")
@click.option("--out", type=click.Path(dir_okay=False),
              help="Write the curve as simulation JSON (the shape `snapbench analyze` reads).")
@click.option("--modes", "modes_text", default="", metavar="N[,N...|A-B]",
              help="Also check the path against these non-axisymmetric Fourier modes (e.g. "
                   "1-4): where a 3D shell would first leave it (n_asym_*, v_asym_*, p_asym_*).")
@click.option("--rounded", is_flag=True,
              help="Round the hinge corners as Fig. S1 does (rho_i, rho_o of eq. 1; not the "
                   "calibrated default: docs/shell-model.md, What moves p_min).")
@click.option("--shapes", type=click.Path(dir_okay=False),
              help="Draw the deformed cross-section at p_max, p_min, after each snap and at the "
                   "end of each stroke, beside the PV curve (PNG or SVG by the suffix).")
@JSON
def design_simulate(theta_deg, ts_ratio, ro_text, n_thick, g_text, out, modes_text, rounded,
                    shapes, as_json):
    """One PV cycle of the axisymmetric shell model (S4): thresholds and the curve."""
    import json
    import warnings

    from ..design.shell.geometry import Geometry, GeometryError
    from ..design.shell.model import Material, ShellModel, SolverError, simulate, thresholds

    ro = length_mm(ro_text, "--ro")
    g_kpa = pressure_kpa(g_text, "--g", positive=True)
    modes = _modes(modes_text)
    if out:
        writable_file(out, "--out", (".json",))
    if shapes:
        writable_file(shapes, "--shapes", (".png", ".svg"))
    warnings.filterwarnings("ignore", module="felupe")
    try:
        geom = Geometry(theta_deg, ts_ratio * ro, ro_mm=ro, ri_mm=0.2 * ro)
        model = ShellModel(geom, Material(g_kpa=g_kpa), n_thick=n_thick, rounded=rounded)
        curve = simulate(model, modes=modes, keep_states=bool(shapes))
    except GeometryError as e:
        raise BadInput(str(e)) from None
    except SolverError as e:
        click.echo(f"error: the solver failed: {e}", err=True)
        sys.exit(1)
    res = thresholds(curve)
    ro3 = ro ** 3
    res.update({
        "closure_error": None if curve.closure_error != curve.closure_error else curve.closure_error,
        "seconds": round(curve.seconds, 3), "steps": curve.steps, "newton_iterations": curve.newton,
        "notes": curve.notes,
        "curve": {"p_over_g": (curve.infl["p"] / g_kpa).tolist() + (curve.defl["p"] / g_kpa).tolist(),
                  "v_over_ro3": (curve.infl["v"] / ro3).tolist() + (curve.defl["v"] / ro3).tolist(),
                  "y_over_ro": (curve.infl["y"] / ro).tolist() + (curve.defl["y"] / ro).tolist()},
    })
    if shapes:
        from ..design.figures import plot_shapes

        plot_shapes(model, curve, shapes)
    if out:
        doc = {"params": {"theta_deg": theta_deg, "ts_over_ro": ts_ratio, "ro_mm": ro,
                          "g_kpa": g_kpa, "mesh": n_thick, "rounded": rounded,
                          "model": "snapbench shell",
                          "units": {"p": "kPa", "v": "uL", "d": "mm", "ALLIE": "mJ"}},
               "p": {"infl": curve.infl["p"].tolist(), "defl": curve.defl["p"].tolist()},
               "v": {"infl": curve.infl["v"].tolist(), "defl": curve.defl["v"].tolist()},
               "d": {"infl": curve.infl["y"].tolist(), "defl": curve.defl["y"].tolist()},
               "ALLIE": {"infl": curve.infl["u"].tolist(), "defl": curve.defl["u"].tolist()}}
        with open(out, "w") as f:
            json.dump(doc, f)
    if as_json:
        click.echo(json.dumps(res))
        return

    def fmt(x, digits=4):
        return "—" if x is None else f"{x:.{digits}f}"

    click.echo(f"theta_s {theta_deg} deg, t_s/r_o {ts_ratio}, r_o {ro:g} mm, mesh {n_thick} "
               f"across: {curve.steps} steps in {curve.seconds:.1f} s")
    click.echo(f"  p_max/G {fmt(res['p_max_over_g'])}   p_min/G {fmt(res['p_min_over_g'])}")
    click.echo(f"  isochoric V/r_o^3: inflation {fmt(res['v_max_over_ro3'])}, "
               f"deflation {fmt(res['v_min_over_ro3'])}")
    for name, label in (("infl", "inflation"), ("defl", "deflation")):
        if modes and name in curve.asym:
            click.echo(f"  {label} first loses stability to mode n = {res[f'n_asym_{name}']} at "
                       f"V/r_o^3 {fmt(res[f'v_asym_{name}_over_ro3'])}, "
                       f"p/G {fmt(res[f'p_asym_{name}_over_g'])}")
        elif modes:
            click.echo(f"  {label} stays stable in modes {', '.join(map(str, modes))}")
    for note in curve.notes:
        click.echo(f"  note: {note}")


def _modes(text: str) -> tuple:
    """'1-4' or '1,2,5' -> the Fourier modes (n >= 1); '' -> none."""
    out = set()
    try:
        for part in filter(None, (t.strip() for t in text.split(","))):
            lo, dash, hi = part.partition("-")
            out.update(range(int(lo), int(hi if dash else lo) + 1))
    except ValueError:
        raise BadInput(f"--modes {text!r}: give numbers like 1-4 or 1,2,5") from None
    if any(n < 1 for n in out):
        raise BadInput("--modes: Fourier modes are n >= 1 (n = 0 is the axisymmetric model)")
    return tuple(sorted(out))


@design.command("study", short_help="The shell model over a (theta_s, t_s/r_o) grid (S6.1), or a lab's files.")
@click.option("--grid", "grid_name", default="default", show_default=True,
              type=click.Choice(["default"]), help="S6.1: theta 20-55 deg by 2.5, t_s/r_o "
              "0.05-0.20 by 0.01 (--theta/--ts override its axes).")
@click.option("--theta", "theta_axis", default=None, help="Own theta axis, start:stop:step (deg).")
@click.option("--ts", "ts_axis", default=None, help="Own t_s/r_o axis, start:stop:step.")
@click.option("--mesh", default=DEFAULT_MESH, show_default=True, type=click.IntRange(1, 16),
              help="Elements across the shell thickness.")
@click.option("--workers", default=2, show_default=True, type=click.IntRange(1, 256),
              help="Local processes.")
@click.option("--scheduler", default=None, help="dask.distributed scheduler, tcp://HOST:PORT.")
@click.option("--cache", "cache_dir", default="runs/study-cache", show_default=True,
              type=click.Path(file_okay=False), help="One file per point: rerunning resumes.")
@click.option("--out", default=None, type=click.Path(dir_okay=False),
              help="Dataset JSON to write (default: runs/study-mesh<N>.json; the shipped "
                   "datasets in design/data/ are replaced only by naming them).")
@click.option("--import", "imports", multiple=True, type=click.Path(exists=True),
              help="Build the study from simulation JSON files (e.g. Abaqus results in the "
                   "shape `snapbench analyze` reads) or folders of them instead of simulating; needs --out.")
def design_study(grid_name, theta_axis, ts_axis, mesh, workers, scheduler, cache_dir, out,
                 imports):
    """Run the shell model over a (theta_s, t_s/r_o) grid (S6.1); resumable, cached per point.
    With --import, a study from a lab's own simulation files (`design chart --study` reads it)."""
    import platform

    from .. import __version__ as version
    from ..design.shell.model import MODEL_VERSION
    from ..design.shell.study import DEFAULT_GRID, StudyError, grid_points, \
        import_simulations, run_study, write_dataset

    command = "snapbench design study " + " ".join(sys.argv[3:])
    if imports:
        if not out:
            raise BadInput("--import needs --out: the dataset file to write")
        writable_file(out, "--out", (".json",))
        from pathlib import Path

        files = []
        for x in imports:
            files += sorted(Path(x).glob("*.json")) if os.path.isdir(x) else [Path(x)]
        results = import_simulations(files)
        write_dataset(results, out, {"command": command, "model": "imported", "snapbench": version,
                                     "files": [str(f) for f in files]})
        failed = [r for r in results if r["status"] != "ok"]
        click.echo(f"{len(results)} files, {len(failed)} not usable -> {out}")
        for r in failed[:20]:
            click.echo(f"  {r['source']}: {r['reason']}")
        return

    theta = theta_axis or DEFAULT_GRID["theta_deg"]
    ts = ts_axis or DEFAULT_GRID["ts_over_ro"]
    if out is None:
        os.makedirs("runs", exist_ok=True)
        out = os.path.join("runs", f"study-mesh{mesh}.json")
    writable_file(out, "--out", (".json",))
    try:
        points = grid_points(theta, ts, mesh)
        t0 = time.perf_counter()
        results = run_study(points, cache_dir, workers=workers, scheduler=scheduler)
    except StudyError as e:
        raise BadInput(str(e)) from None
    failed = [r for r in results if r["status"] != "ok"]
    write_dataset(results, out, {
        "command": command,
        "grid": {"theta_deg": theta, "ts_over_ro": ts}, "mesh": mesh, "model": MODEL_VERSION,
        "snapbench": version, "python": platform.python_version(),
        "geometry": "docs/shell-model.md (Table S1, ours)",
        "wall_seconds_this_run": round(time.perf_counter() - t0, 1),
        "cpu_seconds_all_points": round(sum(r["seconds"] for r in results), 1)})
    click.echo(f"{len(results)} points, {len(failed)} failed -> {out}")
    for r in failed[:20]:
        click.echo(f"  failed ({r['theta_deg']} deg, {r['ts_over_ro']}): {r['reason']}")


def load_chart(study, calibration=None, material=None):
    """The study's chart, calibrated by CAL.json for ``material`` where one is given."""
    from ..design.calibration import Calibration
    from ..design.chart import Chart, ChartError

    try:
        chart = Chart.load(study)
        return Calibration.load(calibration).chart(chart, material) if calibration else chart
    except ChartError as e:
        raise BadInput(str(e)) from None



@design.command("chart", short_help="The selection chart of Fig. 3B / S17-S20 (S6.1).")
@click.option("--out", required=True, type=click.Path(dir_okay=False),
              help="Image to write: .png or .svg.")
@click.option("--quantity", "quantities", multiple=True, default=("p_max", "p_min"),
              show_default=True, help="Chart(s) to draw: p_max, p_min, dv, dv_min, dy, du, "
              "p_ratio, dv_ratio, dpdf; or all.")
@click.option("--g", "g_text", default=None, help="Material G, to label the inset in kPa.")
@CALIBRATION
@click.option("--material", default=None, type=click.Choice(["pdms", "dragon-skin-30"]),
              help="The calibration's material (default: its only one).")
@STUDY
def design_chart(out, quantities, g_text, calibration, material, study):
    """The selection chart (S6.1, Fig. 3B / S17-S20) from the study dataset. With
    --calibration, p_max and p_min as calibrated by measured actuators, with contours of their
    standard deviation (dotted) and the measured actuators (triangles)."""
    from ..design.chart import QUANTITIES
    from ..design.figures import plot_chart

    writable_file(out, "--out", (".png", ".svg"))
    qs = list(QUANTITIES) if "all" in quantities else list(quantities)
    bad = [q for q in qs if q not in QUANTITIES]
    if bad:
        raise BadInput(f"unknown --quantity {', '.join(bad)}: one of {', '.join(QUANTITIES)}")
    chart = load_chart(study, calibration, material)
    g_kpa = pressure_kpa(g_text, "--g", positive=True) if g_text else None
    plot_chart(chart, out, quantities=qs, g_kpa=g_kpa)
    click.echo(f"{out}: {', '.join(qs)} over {len(chart.points)} study points "
               f"({chart.provenance.get('model', '?')}, mesh {chart.provenance.get('mesh', '?')})")




@design.command("invert", short_help="Geometries with target thresholds (S6.2, S6.3).")
@click.option("--pmax", "pmax_text", required=True, help="Target p_max, e.g. 24kPa.")
@click.option("--pmin", "pmin_text", required=True, help="Target p_min, e.g. 12kPa.")
@click.option("--g", "g_text", help="Material G (S6.2); leave out with --dvmax/--dvmin (S6.3).")
@click.option("--ro", "ro_text", default="10mm", show_default=True, help="Radius r_o (S6.2).")
@click.option("--dvmax", "dvmax_text", help="S6.3: target isochoric volume on inflation (uL).")
@click.option("--dvmin", "dvmin_text", help="S6.3: target isochoric volume on deflation (uL).")
@click.option("--refine", is_flag=True,
              help="S6.2: correct each design against the shell model until its simulated "
                   "thresholds are within 1 % (a PV cycle per iteration, at the study's mesh).")
@click.option("--workers", default=2, show_default=True, type=click.IntRange(1, 256),
              help="Processes for --refine.")
@CALIBRATION
@click.option("--material", default=None, type=click.Choice(["pdms", "dragon-skin-30"]),
              help="The calibration's material (default: its only one).")
@JSON
@STUDY
def design_invert(pmax_text, pmin_text, g_text, ro_text, dvmax_text, dvmin_text, refine,
                  workers, calibration, material, as_json, study):
    """Geometries with target thresholds: every contour intersection (S6.2), or with target
    isochoric volumes also G and r_o (S6.3). Unreachable targets exit 2 with the range.
    --refine then simulates each design and corrects it until the model agrees (with
    --calibration: the model plus the calibrated discrepancy at each trial geometry)."""
    from dataclasses import asdict, replace

    from ..analysis.importers import VOLUME_UNITS
    from ..design.chart import BUCKLE_WARN, FOLD_WARN, ChartError

    pmax = pressure_kpa(pmax_text, "--pmax")
    pmin = pressure_kpa(pmin_text, "--pmin")
    if not pmax > 0 or not pmin < pmax:
        raise BadInput(f"targets need 0 < p_max and p_min < p_max (got {pmax:g} and {pmin:g} kPa)")
    chart = load_chart(study, calibration, material)
    four = dvmax_text is not None or dvmin_text is not None
    if refine and four:
        raise BadInput("--refine takes the S6.2 targets (--g), not --dvmax/--dvmin")
    try:
        if four:
            if g_text or dvmax_text is None or dvmin_text is None:
                raise BadInput("S6.3 design takes --dvmax and --dvmin and no --g (G and r_o "
                               "are outputs)")
            dvmax = checked(quantity(dvmax_text, "--dvmax", VOLUME_UNITS, "ul",
                                       "520uL or 0.52mL"), "--dvmax", dvmax_text, True)
            dvmin = checked(quantity(dvmin_text, "--dvmin", VOLUME_UNITS, "ul",
                                       "300uL or 0.3mL"), "--dvmin", dvmin_text, True)
            designs = chart.invert_four(pmax, pmin, dvmax, dvmin)
        else:
            if not g_text:
                raise BadInput("give --g (S6.2) or --dvmax and --dvmin (S6.3)")
            g_kpa = pressure_kpa(g_text, "--g", positive=True)
            ro = length_mm(ro_text, "--ro")
            designs = [replace(d, g_kpa=g_kpa)
                       for d in chart.invert(pmax / g_kpa, pmin / g_kpa, ro)]
    except ChartError as e:
        raise BadInput(str(e)) from None
    sims = [None] * len(designs)
    if refine:
        from ..design.refine import refine_designs

        if not as_json:
            click.echo(f"refining {len(designs)} design(s) against the shell model (mesh "
                       f"{chart.provenance.get('mesh', 4)}, a PV cycle per iteration) ...",
                       err=True)
        target = (pmax / g_kpa, pmin / g_kpa)
        refined = refine_designs(chart, [(d, target) for d in designs], workers=workers,
                                 progress=True)
        sims = [{"p_max_over_g": r.p_max_over_g, "p_min_over_g": r.p_min_over_g,
                 "converged": r.converged, "iterations": r.iterations, "reason": r.reason,
                 "chart_theta_deg": d.theta_deg, "chart_ts_over_ro": d.ts_over_ro}
                for d, r in zip(designs, refined)]
        designs = [replace(chart.design(r.theta_deg, r.ts_over_ro, ro), g_kpa=g_kpa)
                   for r in refined]
    designs = [asdict(d) | ({"simulated": s} if s else {}) for d, s in zip(designs, sims)]
    if as_json:
        click.echo(json.dumps({"designs": designs}))
        return
    for i, d in enumerate(designs, 1):
        click.echo(f"design {i}: theta_s {d['theta_deg']:.2f} deg, t_s/r_o {d['ts_over_ro']:.4f} "
                   f"(t_s {d['ts_mm']:.3f} mm), G {d['g_kpa']:.4g} kPa, r_o {d['ro_mm']:.4g} mm")
        if d.get("simulated"):
            m = d["simulated"]
            pm = "none" if m["p_max_over_g"] is None else f"{m['p_max_over_g'] * d['g_kpa']:.2f}"
            pn = "none" if m["p_min_over_g"] is None else f"{m['p_min_over_g'] * d['g_kpa']:.2f}"
            click.echo(f"  simulated: p_max {pm} kPa, p_min {pn} kPa after {m['iterations']} "
                       f"cycle(s) from the chart's ({m['chart_theta_deg']:.2f} deg, "
                       f"{m['chart_ts_over_ro']:.4f})"
                       + ("" if m["converged"] else f"; not within 1 %: {m['reason']}"))
        sens = d["sensitivity"]
        click.echo(f"  dp_max/dtheta {sens.get('dp_max_dtheta_per_deg', float('nan')):+.5f} G/deg, "
                   f"dp_max/d(t_s/r_o) {sens.get('dp_max_dts_over_ro', float('nan')):+.4f} G; "
                   f"stroke {d['values'].get('dy', float('nan')):.3f} r_o; "
                   f"r_o^2 dp/dF_y {d['values'].get('dpdf', float('nan')):.3f}")
        buckle = d["values"].get("buckle")
        if buckle is not None and buckle < BUCKLE_WARN:
            click.echo(f"  caution: the cone buckles out of axisymmetry at {buckle:.2f} of its "
                       "p_max; a real shell's p_max may lie below the chart's "
                       "(docs/shell-model.md, 3D stability)")
        fold = d["values"].get("fold")
        if fold is not None and fold >= FOLD_WARN:
            click.echo("  caution: here the model's state at p_min has a fold passing through "
                       "itself, where its p_min is least trustworthy (at two of the three "
                       "published points of this kind the paper's p_min is 0.011-0.015 G "
                       "higher: docs/shell-model.md, What moves p_min)")


@design.command("actuators", short_help="The piano demonstrator's actuators (S8).")
@click.option("--melody", required=True, help="Built-in melody (ode-to-joy).")
@click.option("--material", default="pdms", show_default=True,
              type=click.Choice(["pdms", "dragon-skin-30"]), help="Actuator material (sets G).")
@RO
@click.option("--supply", "supply_text", default="60kPa", show_default=True,
              help="Highest pressure the supply delivers.")
@click.option("--gap", "gap_text", default="1.8kPa", show_default=True,
              help="Smallest difference between two actuators' thresholds (S8).")
@click.option("--out", type=click.Path(dir_okay=False),
              help="Also draw the chart with the actuators marked (Fig. S25): .png or .svg.")
@click.option("--preisach", type=click.Path(dir_okay=False),
              help="Also draw the thresholds in the Preisach plane (Fig. 4D): .png or .svg.")
@CALIBRATION
@JSON
@STUDY
def design_actuators(melody, material, ro_text, supply_text, gap_text, out, preisach,
                     calibration, as_json, study):
    """The piano demonstrator's actuators (S8): orderings, thresholds, geometries (with
    --calibration, on the chart calibrated for --material)."""
    from ..design.sequence import melodies, solver as sequence
    from ..design.demonstrator import MATERIALS, DemonstratorError, design_actuators

    w = melodies.builtin(melody)
    result = sequence.solve(w, max_solutions=1)
    if not result.feasible:
        raise BadInput(f"{melody} cannot be played: " + (sequence.explain_unplayable(w) or ""))
    sol = result.solutions[0]
    g_kpa = MATERIALS[material]
    ro = length_mm(ro_text, "--ro")
    if out:
        writable_file(out, "--out", (".png", ".svg"))
    if preisach:
        writable_file(preisach, "--preisach", (".png", ".svg"))
    chart = load_chart(study, calibration, material)
    supply = pressure_kpa(supply_text, "--supply", positive=True)
    try:
        acts = design_actuators(chart, sol.s_max, sol.s_min, g_kpa, supply_kpa=supply,
                                gap_kpa=pressure_kpa(gap_text, "--gap", positive=True))
    except DemonstratorError as e:
        raise BadInput(str(e)) from None
    if preisach:
        from ..design.demonstrator import allowed
        from ..design.figures import plot_preisach

        plot_preisach(chart, acts, g_kpa, preisach, candidates=allowed(chart, g_kpa,
                                                                       supply_kpa=supply),
                      s_max=sol.s_max, s_min=sol.s_min)
    if out:
        from ..design.demonstrator import TABLE_S5
        from ..design.figures import plot_chart

        # the paper's actuators for the paper's melody, in grey (Table S5)
        ref = [(k, *v) for k, v in TABLE_S5.items()] if melody == "ode-to-joy" else []
        plot_chart(chart, out, markers=[(a.name, a.theta_deg, a.ts_over_ro) for a in acts],
                   reference=ref, g_kpa=g_kpa)
    doc = {"s_max": sol.s_max, "s_min": sol.s_min, "g_kpa": g_kpa, "ro_mm": ro,
           "actuators": [a.__dict__ for a in acts]}
    if as_json:
        click.echo(json.dumps(doc))
        return
    click.echo(f"s_max {' < '.join(sol.s_max)}; s_min {' < '.join(sol.s_min)} ({material}, "
               f"G {g_kpa:g} kPa, r_o {ro:g} mm)")
    click.echo("note  p_max kPa  p_min kPa  theta_s deg  t_s/r_o")
    for a in acts:
        click.echo(f"{a.name:4}  {a.p_max_kpa:9.2f}  {a.p_min_kpa:9.2f}  {a.theta_deg:11.2f}  "
                   f"{a.ts_over_ro:7.4f}")

