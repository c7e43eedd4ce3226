"""`snapbench design calibrate | query`: the chart corrected by measured actuators, and what to
mould next (docs/calibration.md)."""

from __future__ import annotations

import json

import click

from .common import (CALIBRATION, CATALOG, JSON, RO, STUDY, BadInput, design, length_mm,
                     midi_voice, pressure_kpa, read_melody, writable_file)

MATERIAL_NAMES = ("pdms", "dragon-skin-30")


def _melody_design(cal_chart, notes, material, ro, supply, play_gap):
    """The robust placement of ``notes`` on the calibrated chart (as the demo places it)."""
    from ..design import closedloop as cl
    from ..design.demonstrator import MATERIALS, DemonstratorError
    from ..design.sequence import solver as sequence

    res = sequence.solve(list(notes), max_solutions=1)
    if not res.feasible:
        raise BadInput("no threshold ordering plays this melody: "
                       + " ".join((sequence.explain_unplayable(list(notes)) or "").split()[:40]))
    sol = res.solutions[0]
    g_kpa = MATERIALS[material]
    tol = cl.Tolerances()
    placed = {}
    for name, chart in (("calibrated", cal_chart), ("model", cal_chart.base)):
        try:
            placed[name] = cl.robust_placement(chart, sol.s_max, sol.s_min, g_kpa, ro, tol,
                                               gap_kpa=play_gap, supply_kpa=supply)
        except DemonstratorError as e:
            if name == "calibrated":
                raise BadInput("the melody's thresholds cannot be placed on the calibrated "
                               f"chart: {e}") from None
    return {"acts": placed["calibrated"], "near": placed.get("model", []),
            "s_max": list(sol.s_max), "s_min": list(sol.s_min), "g_kpa": g_kpa, "tol": tol,
            "gap_kpa": play_gap, "supply_kpa": supply}


@design.command("calibrate", short_help="Correct the chart by the catalog's measured actuators.")
@CATALOG
@click.option("--where", default=None,
              help='Which runs, as `runs list --where` (e.g. "batch = B2"); every PV run '
                   "with an actuator by default.")
@click.option("--out", required=True, type=click.Path(dir_okay=False),
              help="The calibration to write (CAL.json).")
@click.option("--pool-materials", "pool", is_flag=True,
              help="One discrepancy field of all materials (default: one per material).")
@click.option("--suggest", "k", default=0, show_default=True, type=click.IntRange(0, 50),
              help="Also propose K geometries to mould and measure next.")
@click.option("--melody", default=None,
              help="With --suggest: make the chart sure where this melody's design lies.")
@click.option("--notes", "notes_text", default=None, help='With --suggest: the melody as notes.')
@click.option("--midi", default=None, type=click.Path(dir_okay=False),
              help="With --suggest: the melody from a monophonic MIDI file.")
@midi_voice
@click.option("--material", default="pdms", show_default=True,
              type=click.Choice(MATERIAL_NAMES), help="The melody's material (sets G).")
@RO
@click.option("--supply", "supply_text", default="60kPa", show_default=True,
              help="With a melody: the supply's highest pressure.")
@click.option("--play-gap", "play_text", default="0.5kPa", show_default=True,
              help="With a melody: the least separation the valve plays between.")
@click.option("--ceiling", "ceiling_text", default="60kPa", show_default=True,
              help="With --suggest: the rig's pressure ceiling (valve.max_kpa); a suggestion's "
                   "p_max stays below 85 % of it, so that its PV run can snap it.")
@JSON
@STUDY
def design_calibrate(catalog, where, out, pool, k, melody, notes_text, midi, track, channel,
                     material, ro_text, supply_text, play_text, ceiling_text, as_json, study):
    """Fit the chart's discrepancy (measured - model) for p_max/G and p_min/G to the
    catalog's characterised actuators: a Gaussian process over (theta_s, t_s/r_o) with the
    chart as its prior mean, a Matérn kernel and each measurement's own variance (its cycles'
    spread, the casting scatter of G, the mould's scatter), one field per material unless
    --pool-materials (docs/calibration.md).

    \b
    Each run's G: the batch's stated G (--actuator G=...), else the median slope-based G of
    the batch's actuators (`analyze` reports each one's), else the material's nominal G.
    Runs without an actuator geometry, off the chart's family (r_i/r_o 0.2) or region, or
    not finished are skipped and counted. The simulated rig's truth (a run file's
    `simulated` attribute) is never read: the catalog does not hold it.

    With --suggest K: K geometries whose measurement would most reduce the chart's
    uncertainty (its mean standard deviation) where the melody's design lies (with
    --melody/--notes/--midi: within 5 deg and 0.02 of its actuators as placed on the
    calibrated chart and on the model's, between which its redesign moves; each with the
    design's expected yield after it), or over the whole chart; each with its expected
    gain. None is a geometry already measured,
    and each is one the rig can characterise (p_max below 85 % of --ceiling for --material's
    G, its snap within the syringe's stroke).

    CAL.json is read by `design query|chart|invert|actuators` and `demo` (--calibration),
    and only with the study it was fitted on.
    """
    from ..design.calibration import CalibrationError, calibrate, loo_z, suggest
    from ..records.catalog import CatalogError, connect, select
    from .design_shell import load_chart

    writable_file(out, "--out", (".json",))
    given = [x for x in (melody, notes_text, midi) if x is not None]
    if given and not k:
        raise BadInput("--melody, --notes and --midi choose what --suggest K raises: give "
                       "--suggest")
    notes = read_melody(melody, notes_text, midi, track, channel) if given else None
    ro = length_mm(ro_text, "--ro")
    supply = pressure_kpa(supply_text, "--supply", positive=True)
    play_gap = pressure_kpa(play_text, "--play-gap", positive=True)
    ceiling = pressure_kpa(ceiling_text, "--ceiling", positive=True)
    chart = load_chart(study)
    try:
        con = connect(catalog)
        try:
            rows = select(con, where)
        finally:
            con.close()
    except CatalogError as e:
        raise BadInput(str(e)) from None
    try:
        cal = calibrate(rows, chart, pool=pool, where=where)
    except CalibrationError as e:
        raise BadInput(str(e)) from None
    cal.save(chart, out)
    doc = {"measurements": len(cal.measurements), "out": out, "skipped": cal.skipped,
           "study": cal.study, "materials": {}}
    for name, fields in cal.fields.items():
        ms = [m for m in cal.measurements if pool or m.material == name]
        entry = {"measurements": len(ms),
                 "g_sources": {s: sum(m.g_source == s for m in ms)
                               for s in sorted({m.g_source for m in ms})},
                 "casting_outliers": _casting_outliers(ms)}
        for q, f in fields.items():
            z = loo_z(f)
            worst = int(max(range(len(z)), key=lambda i: abs(z[i]))) if z else None
            entry[q] = {"amplitude": f.amplitude, "length_scale": list(f.length),
                        "chi2": f.chi2, "dof": len(f.residual), "p_value": f.p_value,
                        "least_consistent": None if worst is None else {
                            "id": ms[worst].id, "path": ms[worst].path, "loo_z": z[worst]}}
        doc["materials"][name] = entry
    if k:
        fname, _ = cal.field_for(None if pool else material)
        cc = cal.chart(chart, fname if not pool else None)
        dsg = None
        if notes is not None:
            dsg = _melody_design(cc, notes, material, ro, supply, play_gap)
        from ..design.demonstrator import MATERIALS
        from ..protocols.pv import PVParams

        pv = PVParams()
        g = (dsg or {}).get("g_kpa") or MATERIALS[material]
        sugg = suggest(cc, k, design=dsg, ro_mm=ro, max_p_max_over_g=0.85 * ceiling / g,
                       # the stroke 5 % past the snap, preconditioned 1.5x, within the draw
                       max_dv_over_ro3=pv.draw_ul / pv.precondition_factor / 1.05 / ro ** 3)
        doc["suggest"] = {"objective": "design" if dsg else "chart", "material": fname,
                          "suggestions": [dict(vars(s), ts_mm=s.ts_over_ro * ro)
                                          for s in sugg]}
        if dsg:
            doc["suggest"]["design"] = [a.__dict__ for a in dsg["acts"]]
    if as_json:
        click.echo(json.dumps(doc))
        return
    _show(doc, ro)


def _casting_outliers(ms, limit: float = 3.0) -> list:
    """Actuators whose own slope-based G is more than ``limit`` casting scatters from the G
    their thresholds were divided by: a casting (or a geometry) unlike its batch."""
    out = []
    for m in ms:
        if m.slope_g_kpa is None or m.g_rel_sd <= 0:
            continue
        dev = (m.slope_g_kpa - m.g_kpa) / (m.g_kpa * m.g_rel_sd)
        if abs(dev) > limit:
            out.append({"id": m.id, "path": m.path, "slope_g_kpa": m.slope_g_kpa,
                        "g_kpa": m.g_kpa, "deviation": dev})
    return out


def _show(doc: dict, ro: float) -> None:
    click.echo(f"{doc['measurements']} measured actuators -> {doc['out']}")
    if doc["skipped"]:
        click.echo("skipped: " + "; ".join(f"{n} {why}" for why, n in
                                           sorted(doc["skipped"].items())))
    for name, e in doc["materials"].items():
        src = ", ".join(f"{n} {s}" for s, n in e["g_sources"].items())
        click.echo(f"{name}: {e['measurements']} actuators (G: {src})")
        for q in ("p_max", "p_min"):
            f = e[q]
            lc = f["least_consistent"]
            click.echo(f"  {q}/G discrepancy: amplitude {f['amplitude']:.2g}, length scales "
                       f"{f['length_scale'][0]:.2f} x {f['length_scale'][1]:.2f} of the "
                       f"domain; chart alone chi2 {f['chi2']:.1f} on {f['dof']} "
                       f"(p {f['p_value']:.2g})"
                       + (f"; least consistent {lc['id']} (z {lc['loo_z']:+.1f})" if lc else ""))
        for o in e["casting_outliers"]:
            click.echo(f"  caution: {o['id']}'s slope gives G {o['slope_g_kpa']:.0f} kPa, "
                       f"{o['deviation']:+.1f} casting scatters from {o['g_kpa']:.0f} kPa "
                       "(a casting or geometry unlike its batch)")
    s = doc.get("suggest")
    if s:
        where = ("within 5 deg and 0.02 of the melody's designs" if s["objective"] == "design"
                 else "over the chart")
        click.echo(f"mould next ({s['material']}; each lowers the mean sd of p/G {where}"
                   + ("; the design's expected yield after it" if s["objective"] == "design"
                      else "") + "):")
        for i, x in enumerate(s["suggestions"], 1):
            click.echo(f"  {i}. theta_s {x['theta_deg']:.2f} deg, t_s/r_o "
                       f"{x['ts_over_ro']:.4f} (t_s {x['ts_mm']:.3f} mm at r_o {ro:g} mm): "
                       f"sd {x['before']:.2g} -> {x['after']:.2g}"
                       + (f"; yield {100 * x['yield_after']:.1f} %"
                          if x.get("yield_after") is not None else ""))


@design.command("query", short_help="The chart's thresholds at one geometry.")
@click.option("--theta", "theta_deg", required=True, type=float, help="Cone angle theta_s (deg).")
@click.option("--ts-ratio", required=True, type=float, help="Shell thickness t_s / r_o.")
@CALIBRATION
@click.option("--material", default=None, type=click.Choice(MATERIAL_NAMES),
              help="The calibration's material (default: its only one).")
@JSON
@STUDY
def design_query(theta_deg, ts_ratio, calibration, material, as_json, study):
    """p_max/G and p_min/G at (theta_s, t_s/r_o), with their standard deviations: 0 on the
    model's chart, the calibrated uncertainty with --calibration. Outside the chart's region
    exits 2."""
    import math

    from .design_shell import load_chart

    chart = load_chart(study, calibration, material)
    out = {}
    for q in ("p_max", "p_min"):
        v = float(chart.value(q, theta_deg, ts_ratio))
        if not math.isfinite(v):
            raise BadInput(f"({theta_deg:g} deg, {ts_ratio:g}) is outside the chart's region "
                           f"(theta_s {chart.theta_axis[0]:g}-{chart.theta_axis[-1]:g} deg, "
                           f"t_s/r_o {chart.ts_axis[0]:g}-{chart.ts_axis[-1]:g}, with "
                           "hysteresis)")
        out[f"{q}_over_g"] = v
        out[f"{q}_over_g_sd"] = float(chart.sd(q, theta_deg, ts_ratio))
    out["calibrated"] = calibration is not None
    if as_json:
        click.echo(json.dumps(out))
        return
    tag = f" (calibrated, {chart.material})" if calibration else " (model's chart)"
    click.echo(f"theta_s {theta_deg:g} deg, t_s/r_o {ts_ratio:g}{tag}: "
               f"p_max/G {out['p_max_over_g']:.4f} ± {out['p_max_over_g_sd']:.4f}, "
               f"p_min/G {out['p_min_over_g']:.4f} ± {out['p_min_over_g_sd']:.4f}")
