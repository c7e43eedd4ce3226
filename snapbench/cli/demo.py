"""`snapbench demo`: the closed loop, from a melody to a verified performance, with the yield
of the design under manufacturing scatter (docs/closed-loop.md)."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import click

from ..errors import InputError, read_number
from .common import (CALIBRATION, EXIT_NO_SOLUTION, JSON, RO, STUDY, BadInput, cli, length_mm,
                     midi_voice, pressure_kpa, read_melody)

STEPS = 6


def _percent(text: str, name: str) -> float:
    t = (text or "").strip()
    try:
        v = read_number(t[:-1], name) / 100 if t.endswith("%") else read_number(t, name)
    except InputError:
        v = float("nan")
    if not 0 <= v < 1:
        raise BadInput(f"{name} {text!r}: give a share such as 5% or 0.05")
    return v


def _curve(chart, theta, ts, ro_mm: float, p_max: float, p_min: float, ceiling_kpa: float,
           g_kpa: float):
    """A built actuator's simulated PV curve (:func:`..mocks.worlds.curve_keys`: its true
    thresholds and G, the chart's volumes and initial slope at its geometry) and the PV run's
    stroke (µL)."""
    from ..mocks.worlds import curve_keys
    from ..protocols.preparation import pv_volume

    keys = curve_keys(chart, theta, ts, ro_mm, p_max, p_min, g_kpa=g_kpa)
    return keys, pv_volume(keys, ceiling_kpa)


def _cautions(chart, a) -> list[str]:
    """Where the chart is least trustworthy at an actuator's geometry (as `design invert`
    warns): the cone buckles before its axisymmetric p_max, or the p_min state is folded."""
    from .design_shell import BUCKLE_WARN, FOLD_WARN

    out = []
    q = chart.quantities
    if "buckle" in q and float(chart.value("buckle", a.theta_deg, a.ts_over_ro)) < BUCKLE_WARN:
        out.append("buckles before its axisymmetric p_max: a real shell's p_max may be lower")
    if "fold" in q and float(chart.value("fold", a.theta_deg, a.ts_over_ro)) >= FOLD_WARN:
        out.append("the p_min state is folded through itself: p_min least trustworthy")
    return out


def _keys_for(cfg, names: list[str]):
    """The simulated rig with a key contact for every note of the melody: the keyboard's
    (D4 G4 A4 B4 C5 D5 on pins 4-8 and 10) where it has them, free digital pins otherwise."""
    from dataclasses import replace

    pins = {n: p for n, p in cfg.keys.pins.items() if n in names}
    used = {cfg.pump.step_pin, cfg.pump.dir_pin, cfg.valve.pin, *pins.values()}
    free = [p for p in range(2, 20) if p not in used]  # an Uno's D2-D13 and A0-A5 (D14-D19)
    rest = [n for n in names if n not in pins]
    if len(rest) > len(free):
        raise BadInput(f"the melody has {len(names)} notes: the simulated keyboard wires at "
                       f"most {len(pins) + len(free)} key contacts")
    pins.update(zip(rest, free))
    return replace(cfg, keys=replace(cfg.keys, pins=pins))


def _write(report: dict) -> None:
    """The report's figures, from what the chain has done so far, and the page."""
    from ..report import draw_figures, write_report

    drawn = draw_figures(report["doc"], report["chart"], report["folder"])
    report["figures"] = {name: path for name, (path, _) in drawn.items()}
    write_report(report["doc"]["report"], report)


def _stop(report: dict, as_json: bool, step: int, what: str, why: str, top=None) -> None:
    """Stop the chain at ``step``: the report says where and why; exit status 1. ``top``: the
    demo's own report, when ``report`` is an earlier round's (it says the round stopped)."""
    doc = report["doc"]
    doc.update(correct=False, stopped={"step": step, "what": what, "reason": why})
    click.echo(f"step {step}/{STEPS} ({what}): {why}", err=True)
    _write(report)
    if top is not None and top is not report:
        top["doc"].update(correct=False, stopped={**doc["stopped"], "report": doc["report"]})
        _write(top)
        doc = top["doc"]
    if as_json:
        click.echo(json.dumps(doc))
    sys.exit(EXIT_NO_SOLUTION)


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
    from ..design.demonstrator import MATERIALS
    from ..design.sequence import solver as sequence
    from .design_shell import load_chart

    t0 = time.monotonic()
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
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise BadInput(f"--out {folder}: is a file; give a folder")
    earlier = [p.name for p in (out.glob("*") if out.is_dir() else ())
               if p.name == "report.html" or p.name.startswith(("piano.", "round-"))]
    if earlier and not overwrite:
        raise BadInput(f"--out {folder} holds an earlier demo ({', '.join(sorted(earlier)[:3])}"
                       f"{', ...' if len(earlier) > 3 else ''}): choose another folder or pass "
                       "--overwrite")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise BadInput(f"--out {folder}: cannot create it ({e.strerror or e})") from None
    # the rounds' catalog indexes this demo's runs only (an earlier demo's are being replaced)
    (out / "catalog.sqlite").unlink(missing_ok=True)
    base = load_chart(study)
    chart = base
    if calibration:
        from ..design.calibration import Calibration

        chart = Calibration.load(calibration).chart(base, material)
    truth = base
    if world_name != "chart":
        from ..mocks.worlds import world

        truth = world(world_name).truth(base)
    n_rounds = rounds or (1 if world_name == "chart" else 2)
    g_kpa = MATERIALS[material]
    say = lambda s: click.echo(s, err=True)  # noqa: E731
    doc: dict = {"intended": list(notes), "played": [], "correct": False,
                 "material": material, "g_kpa": g_kpa, "ro_mm": ro, "placement": placement,
                 "tolerances": vars(tol), "nominal": nominal, "seed": seed,
                 "world": world_name, "report": str(out / "report.html"), "rounds": []}
    report = {"doc": doc, "figures": {}, "chart": chart, "folder": out}

    # 1. qualitative design
    res = sequence.solve(list(notes), max_solutions=1)
    if not res.feasible:
        why = sequence.explain_unplayable(list(notes)) or "no solution"
        doc["witness"] = why
        _stop(report, as_json, 1, "orderings", "no threshold ordering plays this melody: "
              + " ".join(why.splitlines()[:2]))
    sol = res.solutions[0]
    doc.update(s_max=list(sol.s_max), s_min=list(sol.s_min))
    say(f"step 1/{STEPS} (orderings): s_max {' < '.join(map(str, sol.s_max))}; "
        f"s_min {' < '.join(map(str, sol.s_min))}")

    ctx = dict(notes=notes, sol=sol, material=material, g_kpa=g_kpa, ro=ro, tol=tol,
               placement=placement, nominal=nominal, seed=seed, builds=builds,
               workers=workers, scheduler=scheduler, play_gap=play_gap, supply=supply,
               pv_cycles=pv_cycles, step_s=step_s, overwrite=overwrite, truth=truth,
               world=world_name, as_json=as_json, say=say, top=report)
    cal_path = calibration
    for k in range(1, n_rounds + 1):
        final = k == n_rounds
        if n_rounds > 1:
            say(f"round {k}/{n_rounds}: designed on the "
                + (f"chart calibrated by {cal_path}" if cal_path else "model's chart"))
        if final:
            rdoc, rreport = doc, report
        else:  # an earlier round: its own files, figures and page in FOLDER/round-K
            sub = out / f"round-{k}"
            sub.mkdir(exist_ok=True)
            rdoc = {key: doc[key] for key in ("intended", "played", "correct", "material",
                                              "g_kpa", "ro_mm", "placement", "tolerances",
                                              "nominal", "seed", "world", "s_max", "s_min")}
            rdoc["report"] = str(sub / "report.html")
            rreport = {"doc": rdoc, "figures": {}, "chart": chart, "folder": sub}
        rreport["chart"] = chart
        rdoc["calibration"] = cal_path
        _round(rreport, ctx, chart, k, final)
        doc["rounds"].append({"round": k, "calibrated": cal_path is not None,
                              "calibration": cal_path, "correct": bool(rdoc.get("correct")),
                              "played": len(rdoc.get("played", [])),
                              "yield": rdoc.get("yield", {}).get(placement),
                              "stopped": rdoc.get("stopped"), "report": rdoc["report"],
                              "design": [{x: a[x] for x in ("name", "theta_deg", "ts_over_ro")}
                                         for a in rdoc.get("designs", {}).get(placement, [])]})
        if not final:
            _write(rreport)
            cal_path = str(out / f"calibration-{k}.json")
            chart = _recalibrate(base, out, k, material, cal_path, say)
    doc["seconds"] = round(time.monotonic() - t0, 1)
    _write(report)
    if as_json:
        click.echo(json.dumps(doc))
    else:
        _show(doc)
    if not doc["correct"]:
        sys.exit(EXIT_NO_SOLUTION)


def _recalibrate(base, out: Path, k: int, material: str, cal_path: str, say):
    """Index the PV runs of rounds 1 to ``k`` into FOLDER/catalog.sqlite and calibrate the
    chart on them (as `runs index` and `design calibrate` do): the next round's chart."""
    from ..design.calibration import calibrate
    from ..records.catalog import connect, index, select

    con = connect(out / "catalog.sqlite")
    try:
        index(con, [out / f"round-{j}" for j in range(1, k + 1)])
        rows = select(con, "protocol = pv")
    finally:
        con.close()
    cal = calibrate(rows, base)
    cal.save(base, cal_path)
    f = cal.fields[material]
    say(f"calibrated on {len(cal.measurements)} measured actuators -> {cal_path} (p_min/G "
        f"discrepancy amplitude {f['p_min'].amplitude:.2g})")
    return cal.chart(base, material)


def _round(report: dict, c: dict, chart, k: int, final: bool) -> None:
    """Steps 2-6 of one round on ``chart`` into ``report["folder"]``; a stop before anything
    is measured ends the demo (as :func:`_stop`), a performance that fails does not."""
    from ..design import closedloop as cl
    from ..design.demonstrator import DemonstratorError

    doc, out, say = report["doc"], report["folder"], c["say"]
    sol, ro, tol, g_kpa = c["sol"], c["ro"], c["tol"], c["g_kpa"]
    placement, seed = c["placement"], c["seed"]
    # 2. placement and geometry
    inset = tol.reach(ro)
    designs, why = {}, {}
    try:
        designs["rules"], relax, floor = cl.rules_placement(
            chart, sol.s_max, sol.s_min, g_kpa, supply_kpa=c["supply"], inset=inset,
            play_gap_kpa=c["play_gap"])
        doc.update(rules_relaxed=relax, rules_floor_kpa=floor)
    except DemonstratorError as e:
        why["rules"] = str(e)
    try:
        designs["robust"] = cl.robust_placement(chart, sol.s_max, sol.s_min, g_kpa, ro, tol,
                                                gap_kpa=c["play_gap"], supply_kpa=c["supply"],
                                                start=designs.get("rules"))
    except DemonstratorError as e:
        why["robust"] = str(e)
    if placement not in designs:
        _stop(report, c["as_json"], 2, "placement", f"the thresholds cannot be placed: "
              f"{why[placement]}; nothing was built and nothing moved", c["top"])
    acts = designs[placement]
    doc["designs"] = {name: [a.__dict__ for a in v] for name, v in designs.items()}
    relaxed = (f" (sensitivity limits x{doc['rules_relaxed']:g})"
               if doc.get("rules_relaxed", 1) != 1 else "")
    say(f"step 2/{STEPS} (placement, {placement}{relaxed if placement == 'rules' else ''}): "
        + ", ".join(f"{a.name} {a.p_max_kpa:.1f}/{a.p_min_kpa:.1f} kPa" for a in acts))

    # 3. manufacture: each round casts anew (round 1 keeps the seed's draws as before)
    draws = cl.Draws.sample(1, len(acts), seed if k == 1 else _round_seed(seed, k))
    built = cl.build(c["truth"], acts, g_kpa, ro, cl.Tolerances.none() if c["nominal"] else tol,
                     draws)
    from ..instruments.config import load

    cfg = _keys_for(load("sim"), [a.name for a in acts])
    models, truth = {}, {}
    for i, a in enumerate(acts):
        pmax, pmin = float(built.p_max[0, i]), float(built.p_min[0, i])
        models[a.name] = _curve(chart.base if hasattr(chart, "base") else chart,
                                built.theta_deg[0, i], built.ts_over_ro[0, i], ro, pmax, pmin,
                                cfg.valve.max_kpa, float(built.g_kpa[0, i]))
        truth[a.name] = {"p_max": pmax, "p_min": pmin, "g_kpa": float(built.g_kpa[0, i]),
                         "theta_deg": float(built.theta_deg[0, i]),
                         "ts_over_ro": float(built.ts_over_ro[0, i])}
    say(f"step 3/{STEPS} (manufacture{', nominal' if c['nominal'] else f', seed {seed}'}): G "
        + ", ".join(f"{n} {t['g_kpa']:.0f}" for n, t in truth.items()) + " kPa")

    # 4. characterisation
    from .run_piano import characterise_sim

    from ..records.actuators import RI_OVER_RO, Actuator

    perf = out / "piano.h5"
    batch = f"demo-{seed}" if k == 1 else f"demo-{seed}-r{k}"
    # what the bench knows of each casting: the designed geometry, the material, the batch
    records = {a.name: Actuator(id=f"demo-{a.name}" + ("" if k == 1 else f"-r{k}"),
                                theta_s_deg=a.theta_deg, t_s_mm=a.ts_over_ro * ro, r_o_mm=ro,
                                r_i_mm=RI_OVER_RO * ro, material=c["material"],
                                batch=batch).to_json() for a in acts}
    th, line = characterise_sim(cfg, models, str(perf), c["pv_cycles"], True, c["overwrite"],
                                actuators=records,
                                simulated={n: {"built": t, "world": c["world"]}
                                           for n, t in truth.items()})
    lost = [n for n, r in th.items() if r["p_max_kpa"] is None or r["p_min_kpa"] is None]
    if lost:
        _stop(report, c["as_json"], 4, "characterisation", f"the PV runs of {', '.join(lost)} "
              "found no p_max or p_min (their run files say more)", c["top"])
    doc["actuators"] = [{"name": a.name, "record": records[a.name],
                         "theta_deg": a.theta_deg, "ts_over_ro": a.ts_over_ro,
                         "p_max_kpa_design": a.p_max_kpa, "p_min_kpa_design": a.p_min_kpa,
                         "p_max_kpa_true": truth[a.name]["p_max"],
                         "p_min_kpa_true": truth[a.name]["p_min"],
                         "g_kpa_true": truth[a.name]["g_kpa"],
                         "p_max_kpa_measured": th[a.name]["p_max_kpa"],
                         "p_min_kpa_measured": th[a.name]["p_min_kpa"],
                         "pv_run": str(th[a.name]["source"]),
                         "cautions": _cautions(chart, a)} for a in acts]
    say(f"step 4/{STEPS} (characterisation): measured "
        + ", ".join(f"{n} {r['p_max_kpa']:.2f}/{r['p_min_kpa']:.2f}" for n, r in th.items())
        + " kPa")

    # 5. the performance (a refusal is reported, and the yield still computed)
    _perform(report, c["notes"], th, line, cfg, perf, c["play_gap"], c["step_s"], say)
    # 6. the yield: builds of the world's truth, judged by the chain
    if c["builds"]:
        _yield(report, chart, designs, c["notes"], sol, g_kpa, ro, tol, c["play_gap"],
               c["supply"], c["builds"], seed, c["workers"], c["scheduler"], out, say,
               truth=c["truth"])


def _round_seed(seed: int, k: int) -> int:
    """Round k's casting seed: independent of round 1's (``seed``) and of the yield's."""
    import numpy as np

    return int(np.random.SeedSequence([seed, k]).generate_state(1)[0])


def _yield(report, chart, designs, notes, sol, g_kpa, ro, tol, play_gap, supply, builds, seed,
           workers, scheduler, out: Path, say, truth=None) -> None:
    """The yield of each placement: ``builds`` builds whose thresholds are ``truth``'s (the
    simulated world's; default the chart's), the same draws for every placement and round."""
    from ..design import closedloop as cl

    draws = cl.Draws.sample(builds, len(sol.s_max), seed + 1)
    t = time.monotonic()
    results = {}
    from tqdm import tqdm

    # a bar only where it is worth watching (1,000 builds take about a second)
    with cl.executor(builds, workers, scheduler) as ex, tqdm(
            total=builds * len(designs), unit="build", desc="yield", leave=False,
            disable=builds < cl.IN_PROCESS_BELOW) as bar:
        for name, acts in designs.items():
            b = cl.build(truth if truth is not None else chart, acts, g_kpa, ro, tol, draws)
            results[name] = cl.yield_of(notes, acts, b, sol.s_max, sol.s_min, tol=tol,
                                        gap_kpa=play_gap, high_kpa=supply, executor=ex,
                                        progress=bar.update).as_dict()
    doc = report["doc"]
    doc["yield"] = {k: v["yield"] for k, v in results.items()}
    doc["yield_detail"] = results
    say(f"step 6/{STEPS} (yield, {builds} builds each, {time.monotonic() - t:.1f} s): "
        + "; ".join(f"{k} {100 * v['yield'][0]:.1f} % [{100 * v['yield'][1]:.1f}, "
                    f"{100 * v['yield'][2]:.1f}]" for k, v in results.items()))


def _perform(report, notes, th, line, cfg, perf: Path, play_gap, step_s, say):
    from ..design.performance import Refused
    from ..protocols import registry
    from ..protocols.engine import Answers
    from ..protocols.runner import run_protocol
    from .run_piano import _export_midi, piano_params, plan
    from ..protocols.preparation import sim_setup

    doc = report["doc"]
    try:
        sig, levels, s_max, s_min = plan(notes, th, play_gap, cfg.valve.max_kpa)
    except Refused as e:
        doc["stopped"] = {"step": 5, "what": "performance", "reason": f"refused: {e}"}
        say(f"step 5/{STEPS} (performance): refused: {e}; the valve has not moved")
        return None
    params = piano_params(notes, th, sig, levels, s_max, s_min, step_s, play_gap)
    options, simulated = sim_setup(cfg, None, ())
    outcome = run_protocol(registry.get("piano"), perf, cfg, params,
                           answers=Answers(yes=True), progress=False,
                           sim_options={**options, "line_actuators": line},
                           actuator_meta={"id": "demo piano", "notes": {
                               a["name"]: a["record"] for a in report["doc"]["actuators"]}},
                           simulated_meta={**simulated, "piano": {
                               n: [r["p_max_kpa"], r["p_min_kpa"]] for n, r in th.items()}})
    res = outcome.analysis
    doc.update(correct=bool(res["correct"]), played=res["played"],
               measured_s_max=list(s_max), measured_s_min=list(s_min), steps=res["steps"],
               performance_run=str(perf))
    midi = _export_midi(perf, echo=False)
    doc["midi"] = str(midi)
    say(f"step 5/{STEPS} (performance): {len(res['played'])} of {len(notes)} notes, "
        + ("every note correct" if res["correct"] else
           f"differs from note {(res['first_wrong_note'] or 0) + 1}"))
    return outcome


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
