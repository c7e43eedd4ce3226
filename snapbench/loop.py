"""The closed loop step by step (docs/closed-loop.md, docs/python.md): a melody's orderings,
the thresholds placed on the chart, the actuators "manufactured" with scatter, characterised
on the simulated rig, the performance planned and played, and the yield of both placements;
with several rounds, each designed on the chart calibrated by the rounds before it.

`snapbench demo` is a thin layer over :class:`ClosedLoop`: it reads its options, runs
:meth:`ClosedLoop.run` and prints the document it returns. A notebook calls the steps one at a
time::

    loop = ClosedLoop(notes, "out", world="paper")
    loop.orderings()
    r = loop.new_round()
    r.place(); r.manufacture(); r.characterise(); r.perform(); r.yield_()
    loop.end_round(r)          # files the round; an earlier round calibrates the next
    loop.finish()              # report.html

Every step reports one line through ``say`` (default: nothing). A step that stops the chain
(no ordering plays the melody, thresholds that cannot be placed, a characterisation that
finds no threshold) writes the report, says why, and raises :class:`Stopped`; bad options
raise :class:`..errors.InputError` before anything is built or moves."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable, Sequence

from .design import closedloop as cl
from .errors import InputError

STEPS = 6


class Stopped(Exception):
    """The chain stopped at ``step`` (``what``: orderings, placement, characterisation) for
    ``reason``; ``doc`` is the demo's document, which the report shows. Not bad input: the
    melody cannot be played by this chain (the CLI exits 1)."""

    def __init__(self, step: int, what: str, reason: str, doc: dict) -> None:
        super().__init__(f"step {step}/{STEPS} ({what}): {reason}")
        self.step, self.what, self.reason, self.doc = step, what, reason, doc


def _curve(chart, theta, ts, ro_mm: float, p_max: float, p_min: float, ceiling_kpa: float,
           g_kpa: float):
    """A built actuator's simulated PV curve (:func:`..mocks.worlds.curve_keys`: its true
    thresholds and G, the chart's volumes and initial slope at its geometry) and the PV run's
    stroke (µL)."""
    from .mocks.worlds import curve_keys
    from .protocols.preparation import pv_volume

    keys = curve_keys(chart, theta, ts, ro_mm, p_max, p_min, g_kpa=g_kpa)
    return keys, pv_volume(keys, ceiling_kpa)


def _cautions(chart, a) -> list[str]:
    """Where the chart is least trustworthy at an actuator's geometry (as `design invert`
    warns): the cone buckles before its axisymmetric p_max, or the p_min state is folded."""
    from .design.chart import BUCKLE_WARN, FOLD_WARN

    out = []
    q = chart.quantities
    if "buckle" in q and float(chart.value("buckle", a.theta_deg, a.ts_over_ro)) < BUCKLE_WARN:
        out.append("buckles before its axisymmetric p_max: a real shell's p_max may be lower")
    if "fold" in q and float(chart.value("fold", a.theta_deg, a.ts_over_ro)) >= FOLD_WARN:
        out.append("the p_min state is folded through itself: p_min least trustworthy")
    return out


def keys_for(cfg, names: list[str]):
    """The simulated rig with a key contact for every note of the melody: the keyboard's
    (D4 G4 A4 B4 C5 D5 on pins 4-8 and 10) where it has them, free digital pins otherwise."""
    from dataclasses import replace

    pins = {n: p for n, p in cfg.keys.pins.items() if n in names}
    used = {cfg.pump.step_pin, cfg.pump.dir_pin, cfg.valve.pin, *pins.values()}
    free = [p for p in range(2, 20) if p not in used]  # an Uno's D2-D13 and A0-A5 (D14-D19)
    rest = [n for n in names if n not in pins]
    if len(rest) > len(free):
        raise InputError(f"the melody has {len(names)} notes: the simulated keyboard wires at "
                         f"most {len(pins) + len(free)} key contacts")
    pins.update(zip(rest, free))
    return replace(cfg, keys=replace(cfg.keys, pins=pins))


def round_seed(seed: int, k: int) -> int:
    """Round k's casting seed: independent of round 1's (``seed``) and of the yield's."""
    import numpy as np

    return int(np.random.SeedSequence([seed, k]).generate_state(1)[0])


def _write(report: dict) -> None:
    """The report's figures, from what the chain has done so far, the page, and beside it
    demo.json (the document `demo --json` prints)."""
    import json

    from .report import draw_figures, write_report

    drawn = draw_figures(report["doc"], report["chart"], report["folder"])
    report["figures"] = {name: path for name, (path, _) in drawn.items()}
    write_report(report["doc"]["report"], report)
    Path(report["doc"]["report"]).with_name("demo.json").write_text(json.dumps(report["doc"]))


def _quiet(_: str) -> None:
    pass


class ClosedLoop:
    """The chain of S8 on the simulated rig for ``notes`` (a list, ``"B4 B4 C5"``, or a
    built-in melody's name) into ``folder`` (created; one with an earlier demo only with
    ``overwrite``). Pressures in kPa, lengths in mm.

    ``tol``: the manufacturing tolerances (default :class:`..design.closedloop.Tolerances`);
    ``world``: what the simulated actuators really do (``chart``, ``paper``, ``paper-sharp``:
    docs/calibration.md); ``calibration``: CAL.json to design the first round on; ``study``:
    the study JSON behind the chart (default the shipped one); ``builds``: the yield's Monte
    Carlo builds per placement (0: none), seeded ``seed + 1``; ``say``: where each step's line
    goes."""

    def __init__(self, notes: Sequence[str], folder: str | Path, *, material: str = "pdms",
                 ro_mm: float = 10.0, placement: str = "robust",
                 tol: cl.Tolerances | None = None, nominal: bool = False, seed: int = 0,
                 builds: int = 1000, workers: int = 2, scheduler: str | None = None,
                 play_gap_kpa: float = 0.5, supply_kpa: float = 60.0, pv_cycles: int = 3,
                 step_s: float = 0.25, overwrite: bool = False, world: str = "chart",
                 calibration: str | Path | None = None, study: str | Path | None = None,
                 say: Callable[[str], None] | None = None) -> None:
        from .design.chart import Chart
        from .design.demonstrator import MATERIALS

        self.t0 = time.monotonic()
        if material not in MATERIALS:
            raise InputError(f"material {material!r}: one of {', '.join(MATERIALS)}")
        if placement not in ("robust", "rules"):
            raise InputError(f"placement {placement!r}: robust or rules")
        from .mocks.worlds import WORLDS

        if world != "chart" and world not in WORLDS:
            raise InputError(f"world {world!r}: one of {', '.join(WORLDS)}")
        from .design.sequence.melodies import BUILTIN, parse_notes

        if isinstance(notes, str):
            notes = BUILTIN[notes] if notes in BUILTIN else parse_notes(notes)
        self.notes = list(notes)
        self.material, self.ro, self.placement = material, ro_mm, placement
        self.tol = tol or cl.Tolerances()
        self.nominal, self.seed, self.builds = nominal, seed, builds
        self.workers, self.scheduler = workers, scheduler
        self.play_gap, self.supply = play_gap_kpa, supply_kpa
        self.pv_cycles, self.step_s, self.overwrite = pv_cycles, step_s, overwrite
        self.world = world
        self.say = say or _quiet
        self.g_kpa = MATERIALS[material]
        out = self.folder = Path(folder)
        if out.exists() and not out.is_dir():
            raise InputError(f"--out {folder}: is a file; give a folder")
        earlier = [p.name for p in (out.glob("*") if out.is_dir() else ())
                   if p.name == "report.html" or p.name.startswith(("piano.", "round-"))]
        if earlier and not overwrite:
            raise InputError(f"--out {folder} holds an earlier demo "
                             f"({', '.join(sorted(earlier)[:3])}"
                             f"{', ...' if len(earlier) > 3 else ''}): choose another folder or "
                             "pass --overwrite")
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise InputError(f"--out {folder}: cannot create it ({e.strerror or e})") from None
        # the rounds' catalog indexes this demo's runs only (an earlier demo's are replaced)
        (out / "catalog.sqlite").unlink(missing_ok=True)
        self.base = Chart.load(study)
        self.chart = self.base
        self.calibration = str(calibration) if calibration else None
        if calibration:
            from .design.calibration import Calibration

            self.chart = Calibration.load(calibration).chart(self.base, material)
        self.truth = self.base
        if world != "chart":
            from .mocks.worlds import world as get_world

            self.truth = get_world(world).truth(self.base)
        self.doc: dict = {"intended": self.notes, "played": [], "correct": False,
                          "material": material, "g_kpa": self.g_kpa, "ro_mm": ro_mm,
                          "placement": placement, "tolerances": vars(self.tol),
                          "nominal": nominal, "seed": seed, "world": world,
                          "report": str(out / "report.html"), "rounds": []}
        self.report = {"doc": self.doc, "figures": {}, "chart": self.chart, "folder": out}
        self.solution: Any = None  # the orderings (step 1)
        self.rounds: list[Round] = []

    def stop(self, report: dict, step: int, what: str, why: str):
        """Stop the chain at ``step``: ``report`` (the demo's, or an earlier round's, which
        then says the round stopped in the demo's) says where and why; raises Stopped."""
        doc = report["doc"]
        doc.update(correct=False, stopped={"step": step, "what": what, "reason": why})
        self.say(f"step {step}/{STEPS} ({what}): {why}")
        _write(report)
        if report is not self.report:
            self.doc.update(correct=False, stopped={**doc["stopped"], "report": doc["report"]})
            _write(self.report)
        raise Stopped(step, what, why, self.doc)

    def orderings(self):
        """Step 1: the threshold orderings that play the melody (S7, as `design sequence`);
        the first solution. Stopped (with #2's witness) where none does."""
        from .design.sequence import solver as sequence

        res = sequence.solve(self.notes, max_solutions=1)
        if not res.feasible:
            why = sequence.explain_unplayable(self.notes) or "no solution"
            self.doc["witness"] = why
            self.stop(self.report, 1, "orderings", "no threshold ordering plays this melody: "
                      + " ".join(why.splitlines()[:2]))
        sol = self.solution = res.solutions[0]
        self.doc.update(s_max=list(sol.s_max), s_min=list(sol.s_min))
        self.say(f"step 1/{STEPS} (orderings): s_max {' < '.join(map(str, sol.s_max))}; "
                 f"s_min {' < '.join(map(str, sol.s_min))}")
        return sol

    def new_round(self, final: bool = True) -> "Round":
        """The next round, designed on the current chart (the model's, or the one calibrated
        by the rounds before); ``final``: its files go to the folder itself and its results
        are the demo's, else to FOLDER/round-K with its own page."""
        if self.solution is None:
            self.orderings()
        k = len(self.rounds) + 1
        if final:
            rdoc, rreport = self.doc, self.report
        else:
            sub = self.folder / f"round-{k}"
            sub.mkdir(exist_ok=True)
            rdoc = {key: self.doc[key] for key in (
                "intended", "played", "correct", "material", "g_kpa", "ro_mm", "placement",
                "tolerances", "nominal", "seed", "world", "s_max", "s_min")}
            rdoc["report"] = str(sub / "report.html")
            rreport = {"doc": rdoc, "figures": {}, "chart": self.chart, "folder": sub}
        rreport["chart"] = self.chart
        rdoc["calibration"] = self.calibration
        r = Round(self, k, final, rreport)
        self.rounds.append(r)
        return r

    def end_round(self, r: "Round") -> None:
        """File round ``r`` in the demo's document; after an earlier round, write its page
        and calibrate the chart on every round's PV runs so far (:meth:`recalibrate`)."""
        rdoc = r.doc
        self.doc["rounds"].append({
            "round": r.k, "calibrated": self.calibration is not None,
            "calibration": self.calibration, "correct": bool(rdoc.get("correct")),
            "played": len(rdoc.get("played", [])),
            "yield": rdoc.get("yield", {}).get(self.placement),
            "stopped": rdoc.get("stopped"), "report": rdoc["report"],
            "design": [{x: a[x] for x in ("name", "theta_deg", "ts_over_ro")}
                       for a in rdoc.get("designs", {}).get(self.placement, [])]})
        if not r.final:
            _write(r.report)
            self.recalibrate(r.k)

    def recalibrate(self, k: int):
        """Index the PV runs of rounds 1 to ``k`` into FOLDER/catalog.sqlite and calibrate the
        chart on them (as `runs index` and `design calibrate` do, into
        FOLDER/calibration-K.json): the next round's chart."""
        from .design.calibration import calibrate
        from .records.catalog import connect, index, select

        path = str(self.folder / f"calibration-{k}.json")
        con = connect(self.folder / "catalog.sqlite")
        try:
            index(con, [self.folder / f"round-{j}" for j in range(1, k + 1)])
            rows = select(con, "protocol = pv")
        finally:
            con.close()
        cal = calibrate(rows, self.base)
        cal.save(self.base, path)
        f = cal.fields[self.material]
        self.say(f"calibrated on {len(cal.measurements)} measured actuators -> {path} (p_min/G "
                 f"discrepancy amplitude {f['p_min'].amplitude:.2g})")
        self.calibration = path
        self.chart = cal.chart(self.base, self.material)
        return self.chart

    def finish(self) -> dict:
        """Write report.html from everything done; the demo's document."""
        self.doc["seconds"] = round(time.monotonic() - self.t0, 1)
        _write(self.report)
        return self.doc

    def run(self, rounds: int | None = None) -> dict:
        """Every step of ``rounds`` rounds (default 1 in the chart's world, else 2) and the
        report: the demo's document (``correct``: the last round played the melody exactly).
        Raises :class:`Stopped` where the chain stops."""
        self.orderings()
        n = rounds or (1 if self.world == "chart" else 2)
        for k in range(1, n + 1):
            if n > 1:
                self.say(f"round {k}/{n}: designed on the "
                         + (f"chart calibrated by {self.calibration}" if self.calibration
                            else "model's chart"))
            r = self.new_round(final=k == n)
            r.run()
            self.end_round(r)
        return self.finish()


class Round:
    """One design-build-measure round of a :class:`ClosedLoop` (steps 2-6), into
    ``report["folder"]``; each step's results go to ``doc`` (the report's document)."""

    def __init__(self, loop: ClosedLoop, k: int, final: bool, report: dict) -> None:
        self.loop, self.k, self.final, self.report = loop, k, final, report
        self.doc = report["doc"]
        self.chart = loop.chart
        self.designs: dict = {}
        self.acts: list = []
        self.cfg: Any = None  # the simulated rig, with a key per note
        self.models: dict = {}
        self.truth: dict = {}
        self.measured: dict = {}
        self.line: dict = {}

    def run(self) -> dict:
        """Steps 2-6; a stop before anything is measured ends the chain (Stopped), a
        performance that fails does not."""
        self.place()
        self.manufacture()
        self.characterise()
        self.perform()
        if self.loop.builds:
            self.yield_()
        return self.doc

    def place(self) -> list:
        """Step 2: both placements on this round's chart (S8's rules, and the robust one);
        the loop's placement's actuators (:class:`..design.demonstrator.DesignedActuator`).
        Stopped where it cannot be placed: nothing is built and nothing moves."""
        from .design.demonstrator import DemonstratorError

        lp, sol, doc = self.loop, self.loop.solution, self.doc
        designs, why = {}, {}
        try:
            designs["rules"], relax, floor = cl.rules_placement(
                self.chart, sol.s_max, sol.s_min, lp.g_kpa, supply_kpa=lp.supply,
                inset=lp.tol.reach(lp.ro), play_gap_kpa=lp.play_gap)
            doc.update(rules_relaxed=relax, rules_floor_kpa=floor)
        except DemonstratorError as e:
            why["rules"] = str(e)
        try:
            designs["robust"] = cl.robust_placement(
                self.chart, sol.s_max, sol.s_min, lp.g_kpa, lp.ro, lp.tol, gap_kpa=lp.play_gap,
                supply_kpa=lp.supply, start=designs.get("rules"))
        except DemonstratorError as e:
            why["robust"] = str(e)
        if lp.placement not in designs:
            lp.stop(self.report, 2, "placement", f"the thresholds cannot be placed: "
                    f"{why[lp.placement]}; nothing was built and nothing moved")
        self.designs = designs
        acts = self.acts = designs[lp.placement]
        doc["designs"] = {name: [a.__dict__ for a in v] for name, v in designs.items()}
        relaxed = (f" (sensitivity limits x{doc['rules_relaxed']:g})"
                   if doc.get("rules_relaxed", 1) != 1 else "")
        lp.say(f"step 2/{STEPS} (placement, {lp.placement}"
               f"{relaxed if lp.placement == 'rules' else ''}): "
               + ", ".join(f"{a.name} {a.p_max_kpa:.1f}/{a.p_min_kpa:.1f} kPa" for a in acts))
        return acts

    def manufacture(self) -> dict:
        """Step 3: each actuator cast with the tolerances (none where ``nominal``) in the
        world's truth, round 1 with the loop's seed and each later round anew; per note what
        was built (its true thresholds kPa, G kPa and geometry)."""
        from .instruments.config import load

        lp, acts = self.loop, self.acts
        draws = cl.Draws.sample(1, len(acts), lp.seed if self.k == 1 else round_seed(lp.seed,
                                                                                      self.k))
        built = cl.build(lp.truth, acts, lp.g_kpa, lp.ro,
                         cl.Tolerances.none() if lp.nominal else lp.tol, draws)
        cfg = self.cfg = keys_for(load("sim"), [a.name for a in acts])
        base = self.chart.base if hasattr(self.chart, "base") else self.chart
        for i, a in enumerate(acts):
            pmax, pmin = float(built.p_max[0, i]), float(built.p_min[0, i])
            self.models[a.name] = _curve(base, built.theta_deg[0, i], built.ts_over_ro[0, i],
                                         lp.ro, pmax, pmin, cfg.valve.max_kpa,
                                         float(built.g_kpa[0, i]))
            self.truth[a.name] = {"p_max": pmax, "p_min": pmin,
                                  "g_kpa": float(built.g_kpa[0, i]),
                                  "theta_deg": float(built.theta_deg[0, i]),
                                  "ts_over_ro": float(built.ts_over_ro[0, i])}
        lp.say(f"step 3/{STEPS} (manufacture"
               f"{', nominal' if lp.nominal else f', seed {lp.seed}'}): G "
               + ", ".join(f"{n} {t['g_kpa']:.0f}" for n, t in self.truth.items()) + " kPa")
        return self.truth

    def characterise(self) -> dict:
        """Step 4: a PV run of every built actuator on the simulated rig (FOLDER/piano.NOTE.pv.h5,
        each with the bench's record of the casting: the designed geometry, the material, the
        batch); per note the measured thresholds (kPa). Stopped where one finds none."""
        from .protocols.preparation import characterise_sim
        from .records.actuators import RI_OVER_RO, Actuator

        lp, acts, doc = self.loop, self.acts, self.doc
        perf = self.report["folder"] / "piano.h5"
        suffix = "" if self.k == 1 else f"-r{self.k}"
        batch = f"demo-{lp.seed}{suffix}"
        records = {a.name: Actuator(id=f"demo-{a.name}{suffix}", theta_s_deg=a.theta_deg,
                                    t_s_mm=a.ts_over_ro * lp.ro, r_o_mm=lp.ro,
                                    r_i_mm=RI_OVER_RO * lp.ro, material=lp.material,
                                    batch=batch).to_json() for a in acts}
        th, self.line = characterise_sim(
            self.cfg, self.models, str(perf), lp.pv_cycles, True, lp.overwrite,
            actuators=records, simulated={n: {"built": t, "world": lp.world}
                                          for n, t in self.truth.items()}, say=lp.say)
        self.measured = th
        lost = [n for n, r in th.items() if r["p_max_kpa"] is None or r["p_min_kpa"] is None]
        if lost:
            lp.stop(self.report, 4, "characterisation", f"the PV runs of {', '.join(lost)} "
                    "found no p_max or p_min (their run files say more)")
        truth = self.truth
        doc["actuators"] = [{"name": a.name, "record": records[a.name],
                             "theta_deg": a.theta_deg, "ts_over_ro": a.ts_over_ro,
                             "p_max_kpa_design": a.p_max_kpa, "p_min_kpa_design": a.p_min_kpa,
                             "p_max_kpa_true": truth[a.name]["p_max"],
                             "p_min_kpa_true": truth[a.name]["p_min"],
                             "g_kpa_true": truth[a.name]["g_kpa"],
                             "p_max_kpa_measured": th[a.name]["p_max_kpa"],
                             "p_min_kpa_measured": th[a.name]["p_min_kpa"],
                             "pv_run": str(th[a.name]["source"]),
                             "cautions": _cautions(self.chart, a)} for a in acts]
        lp.say(f"step 4/{STEPS} (characterisation): measured "
               + ", ".join(f"{n} {r['p_max_kpa']:.2f}/{r['p_min_kpa']:.2f}"
                           for n, r in th.items()) + " kPa")
        return th

    def perform(self) -> dict | None:
        """Step 5: the measured orderings checked and the levels placed (refused before the
        valve moves, which the document records), then the piano protocol into
        FOLDER/piano.h5 and piano.mid; its analysis, or None where refused."""
        from .design.performance import Refused
        from .protocols import registry
        from .protocols.engine import Answers
        from .protocols.preparation import export_midi, piano_params, plan, sim_setup
        from .protocols.runner import run_protocol

        lp, doc, th, cfg = self.loop, self.doc, self.measured, self.cfg
        notes = lp.notes
        perf = self.report["folder"] / "piano.h5"
        try:
            sig, levels, s_max, s_min = plan(notes, th, lp.play_gap, cfg.valve.max_kpa)
        except Refused as e:
            doc["stopped"] = {"step": 5, "what": "performance", "reason": f"refused: {e}"}
            lp.say(f"step 5/{STEPS} (performance): refused: {e}; the valve has not moved")
            return None
        params = piano_params(notes, th, sig, levels, s_max, s_min, lp.step_s, lp.play_gap)
        options, simulated = sim_setup(cfg, None, ())
        outcome = run_protocol(
            registry.get("piano"), perf, cfg, params, answers=Answers(yes=True),
            progress=False, sim_options={**options, "line_actuators": self.line},
            actuator_meta={"id": "demo piano", "notes": {
                a["name"]: a["record"] for a in doc["actuators"]}},
            simulated_meta={**simulated, "piano": {
                n: [r["p_max_kpa"], r["p_min_kpa"]] for n, r in th.items()}})
        res = outcome.analysis
        doc.update(correct=bool(res["correct"]), played=res["played"],
                   measured_s_max=list(s_max), measured_s_min=list(s_min), steps=res["steps"],
                   performance_run=str(perf))
        doc["midi"] = str(export_midi(perf)[0])
        lp.say(f"step 5/{STEPS} (performance): {len(res['played'])} of {len(notes)} notes, "
               + ("every note correct" if res["correct"] else
                  f"differs from note {(res['first_wrong_note'] or 0) + 1}"))
        return res

    def yield_(self, builds: int | None = None) -> dict:
        """Step 6: ``builds`` (default the loop's) builds of both placements in the world's
        truth, on the same draws (seed + 1) for every placement and round; per placement the
        share that plays the melody exactly with its 95 % interval (the document's
        ``yield``), and the detail (``yield_detail``)."""
        from tqdm import tqdm

        lp, sol = self.loop, self.loop.solution
        builds = lp.builds if builds is None else builds
        draws = cl.Draws.sample(builds, len(sol.s_max), lp.seed + 1)
        t = time.monotonic()
        results = {}
        # a bar only where it is worth watching (1,000 builds take about a second)
        with cl.executor(builds, lp.workers, lp.scheduler) as ex, tqdm(
                total=builds * len(self.designs), unit="build", desc="yield", leave=False,
                disable=builds < cl.IN_PROCESS_BELOW) as bar:
            for name, acts in self.designs.items():
                b = cl.build(lp.truth, acts, lp.g_kpa, lp.ro, lp.tol, draws)
                results[name] = cl.yield_of(lp.notes, acts, b, sol.s_max, sol.s_min,
                                            tol=lp.tol, gap_kpa=lp.play_gap,
                                            high_kpa=lp.supply, executor=ex,
                                            progress=bar.update).as_dict()
        self.doc["yield"] = {k: v["yield"] for k, v in results.items()}
        self.doc["yield_detail"] = results
        lp.say(f"step 6/{STEPS} (yield, {builds} builds each, {time.monotonic() - t:.1f} s): "
               + "; ".join(f"{k} {100 * v['yield'][0]:.1f} % [{100 * v['yield'][1]:.1f}, "
                           f"{100 * v['yield'][2]:.1f}]" for k, v in results.items()))
        return self.doc["yield"]
