"""What a run needs before its rig connects: the simulated rig's actuator and faults (built
from a world's truth at a geometry, or from thresholds), the run file's actuator record,
and a PV run's stroke; the simulated piano's characterisation and the plan of its
performance. Shared by `snapbench run`, `snapbench demo` and the library (:mod:`snapbench.api`,
:mod:`snapbench.loop`): every check here runs before anything moves, and bad input is one
:class:`InputError`."""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError

DEFAULT_VOLUME_UL = 800.0  # a PV run's stroke where nothing says otherwise


def sim_setup(cfg, actuator_spec: str | None, fault_specs, *, world: str | None = None,
              actuator=None) -> tuple[dict | None, dict]:
    """The simulated rig's actuator and faults (rig config [sim], then the options), checked
    before anything runs: (sim_options, the run file's ``simulated`` attribute).

    With ``world``, the actuator is built from that world's truth at the geometry ``actuator``
    (a :class:`..records.actuators.Actuator`) gives, exactly as designed (no manufacturing
    scatter), with the stated G or the material's nominal one."""
    from ..mocks.rig import Noise, actuator_from_keys, actuator_from_spec, parse_faults

    if not cfg.simulated:
        if actuator_spec or fault_specs or world:
            raise InputError("--sim-actuator, --sim-fault and --world apply to the simulated rig "
                             "only (--rig sim, or a rig config with arduino.port = \"sim\")")
        return None, {}
    faults = [*cfg.sim.faults, *fault_specs]
    simulated: dict = {"faults": faults}
    if world is not None:
        if actuator_spec:
            raise InputError("give the simulated actuator by --sim-actuator or by --world with "
                             "--actuator's geometry, not both")
        keys, simulated["built"] = world_actuator(world, actuator, cfg.valve.max_kpa)
        simulated["world"] = world
        sim = actuator_from_keys(keys)
    else:
        sim, keys = actuator_from_spec(actuator_spec or cfg.sim.actuator)
    simulated["curve"] = keys
    options = {"actuator": sim, "faults": parse_faults(faults),
               "air_ul": cfg.sim.air_ul, "noise": Noise(seed=cfg.sim.seed)}
    return options, simulated


def world_actuator(world: str, actuator, ceiling_kpa: float) -> tuple[dict, dict]:
    """(the simulated PV curve's keys, what was built) of ``actuator``'s geometry in
    ``world``: its true thresholds, and the curve's volumes from the chart. InputError for an
    actuator without a geometry on the chart or a G."""
    import numpy as np

    from ..design.chart import Chart
    from ..mocks.worlds import curve_keys, world as get_world

    if actuator is None or not actuator.on_chart:
        raise InputError("--world builds the simulated actuator from --actuator's geometry: give "
                         "theta, ts and ro (and ri only as the chart's 0.2 ro)")
    g = actuator.nominal_g_kpa()
    if g is None:
        raise InputError("--world needs the actuator's shear modulus: --actuator material=pdms "
                         "(or dragon-skin-30), or the batch's G=...kPa")
    chart = Chart.load()
    theta, ts = actuator.theta_s_deg, actuator.ts_over_ro
    p_max, p_min = (float(x) for x in get_world(world).thresholds(chart, theta, ts))
    if not (np.isfinite(p_max) and np.isfinite(p_min)):
        raise InputError(f"--actuator theta={theta:g} ts/ro={ts:.4g}: outside the chart's region "
                         "(no snapping shell there to simulate)")
    keys = curve_keys(chart, theta, ts, actuator.r_o_mm, p_max * g, p_min * g, g_kpa=g)
    volume = pv_volume(keys, ceiling_kpa)
    built = {"theta_s_deg": theta, "t_s_mm": actuator.t_s_mm, "r_o_mm": actuator.r_o_mm,
             "G_kpa": g, "pv_volume_ul": volume}
    return keys, built


def pv_volume(keys: dict, ceiling_kpa: float) -> float:
    """A PV run's stroke for a simulated curve (µL): 30 % past the inflation snap, less where
    the preconditioning (50 % beyond the range) would take the everted shell near the rig's
    ceiling or past the syringe's draw. InputError where even 5 % past the snap would."""
    import numpy as np

    from ..mocks.physics import synthetic_curve
    from ..protocols.pv import PVParams

    curve = synthetic_curve(**keys)
    up = keys["v_up"]
    v, p, _ = curve.branch_arrays(curve.n_branches - 1)
    over = v[(v > up) & (p > 0.85 * ceiling_kpa)]
    d = PVParams()
    volume = min(1.3 * up, (over[0] if over.size else np.inf) / d.precondition_factor,
                 d.draw_ul / d.precondition_factor)
    if volume < 1.05 * up:
        why = (f"the rig's {ceiling_kpa:g} kPa ceiling" if over.size and over[0] / 1.5 < 1.05 * up
               else f"the {d.draw_ul:g} µL the syringe draws (its snap takes {up:.0f} µL)")
        raise InputError(f"an actuator with p_max {keys['p_max']:.1f} kPa cannot be "
                         f"characterised past its snap within {why}")
    return float(np.floor(volume))


def actuator_record(specs) -> dict:
    """The run file's ``actuator`` attribute from ``--actuator`` (at most one; none: unknown)."""
    from ..records.actuators import Actuator, MetadataError, parse

    specs = list(specs or ())
    if len(specs) > 1:
        raise InputError("--actuator: one actuator per run (a piano performance takes one per "
                         "note as NOTE:SPEC)")
    try:
        return (parse(specs[0]) if specs else Actuator()).to_json()
    except MetadataError as e:
        raise InputError(str(e)) from None


def with_stroke(params, simulated: dict):
    """``params`` with a ``volume_ul`` of None replaced by the simulated actuator's own
    stroke (``simulated["built"]``, from --world), or :data:`DEFAULT_VOLUME_UL`."""
    from dataclasses import replace

    if getattr(params, "volume_ul", 0) is not None:
        return params
    return replace(params, volume_ul=simulated.get("built", {}).get("pv_volume_ul",
                                                                     DEFAULT_VOLUME_UL))


def threshold_row(res: dict, source) -> dict:
    """A PV run's thresholds and their spreads (kPa) as the piano's plan takes them."""
    return {"p_max_kpa": res["p_max_kpa"], "p_min_kpa": res["p_min_kpa"],
            "p_max_std_kpa": res.get("p_max_std_kpa") or 0.0,
            "p_min_std_kpa": res.get("p_min_std_kpa") or 0.0, "source": str(source)}


def characterise_sim(cfg, models: dict, out: str, cycles: int, yes: bool, overwrite: bool,
                     actuators: dict | None = None, simulated: dict | None = None,
                     say=None):
    """PV-characterise every simulated actuator, one run file each beside ``out``
    (``OUT.NOTE.pv.h5``); (thresholds, the conditioned actuators for the line). ``models``:
    {note: (keys, PV volume µL)}, the keys as :func:`..mocks.rig.actuator_from_keys` takes
    them; the run file's ``simulated`` attribute records them, so that `run pv --resume`
    continues a killed characterisation with the same actuator. ``actuators``: per note, the
    run file's ``actuator`` record (what the bench knows; default unknown but for its id);
    ``simulated``: per note, more for its ``simulated`` attribute; ``say``: where each run's
    line goes (default nowhere). InputError where a run file exists and not ``overwrite``."""
    import os

    from ..mocks.rig import actuator_from_keys
    from . import registry
    from .engine import Answers
    from .pv import PVParams
    from .runner import run_protocol

    stem = Path(out).with_suffix("")
    paths = {n: Path(f"{stem}.{n}.pv.h5") for n in models}
    for p in paths.values():
        if p.exists() and not overwrite:
            raise InputError(f"{p} exists (an earlier characterisation): --overwrite replaces it")
    th, line = {}, {}
    for note, (keys, volume) in models.items():
        act = actuator_from_keys(keys)
        act.name = note
        if os.path.exists(paths[note]):
            os.unlink(paths[note])
        if say:
            say(f"characterising {note} (PV, {cycles} cycles) -> {paths[note]}")
        res = run_protocol(registry.get("pv"), paths[note], cfg,
                           PVParams(volume_ul=volume, cycles=cycles),
                           answers=Answers(yes=yes, ask=input),
                           sim_options={"actuator": act},
                           actuator_meta=(actuators or {}).get(note) or {
                               "id": f"sim piano {note}"},
                           simulated_meta={"curve": keys, **(simulated or {}).get(note, {})},
                           progress=False).analysis
        th[note] = threshold_row(res, paths[note])
        line[note] = act  # the same actuator, conditioned by its characterisation
    return th, line


def plan(notes, th: dict, gap_kpa: float, high_kpa: float):
    """The performance of ``notes`` on the thresholds ``th`` (rows as :func:`threshold_row` makes them):
    (signal, levels kPa, s_max, s_min); raises :class:`..design.performance.Refused`."""
    from ..design.performance import Measured, plan_performance

    measured = {n: Measured(r["p_max_kpa"], r["p_min_kpa"], r["p_max_std_kpa"],
                            r["p_min_std_kpa"]) for n, r in th.items()}
    return plan_performance(notes, measured, gap_kpa=gap_kpa, high_kpa=high_kpa)


def piano_params(notes, th: dict, sig, levels, s_max, s_min, step_s: float, gap_kpa: float):
    """The piano protocol's parameters for a planned performance."""
    from .piano import PianoParams

    steps = [list(x) for x in list(sig.preparation) + list(sig.performance)]
    return PianoParams(notes=tuple(notes), thresholds=th, steps=tuple(steps),
                       levels_kpa=tuple(levels), preparation_steps=len(sig.preparation),
                       preparation_notes=tuple(sig.preparation_notes), s_max=tuple(s_max),
                       s_min=tuple(s_min), step_s=step_s, gap_kpa=gap_kpa)


def export_midi(path) -> tuple[Path, int]:
    """FILE.mid beside the piano run file ``path``, of the notes its keys sounded: (its path,
    how many notes)."""
    from ..design.sequence.melodies import write_performance
    from ..records import runfile
    from .piano import key_events

    mid = Path(path).with_suffix(".mid")
    n = write_performance(mid, key_events(runfile.read(path)))
    return mid, n
