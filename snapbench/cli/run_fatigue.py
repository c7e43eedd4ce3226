"""`snapbench run fatigue`: cyclic loading with scheduled PV characterisations (S3.4, Fig. 2B)."""

from __future__ import annotations

import re

import click

from ..errors import InputError, read_number
from .common import SHOW, shown_plainly, BadInput, num as f, parse_list, run, show_files
from .running import execute, run_options

# the simulated actuator of a campaign, unless told otherwise: the paper's viscoelastic shift
# (0.5 kPa after 1000 cycles, recovered within the hour) and a slow fatigue drift to find
SIM_ACTUATOR = "pmax=13.29kPa pmin=4.28kPa visco=0.5kPa drift=-2e-7"
_UNITS = {"": 1.0, "s": 1.0, "min": 60.0, "h": 3600.0}


def parse_duration(text: str, option: str) -> float:
    """``"1h"``, ``"90min"``, ``"30s"``, ``"0"`` -> seconds."""
    m = re.fullmatch(r"\s*([0-9.]+(?:[eE][-+]?[0-9]+)?)\s*(s|min|h)?\s*", str(text))
    if not m:
        raise BadInput(f"{option} {text!r}: expected a duration such as 1h, 90min or 30s")
    try:
        v = read_number(m.group(1), f"{option} {text!r}", example="1h") * _UNITS[m.group(2) or ""]
    except InputError as e:
        raise BadInput(str(e)) from None
    if not v < 1e8:
        raise BadInput(f"{option} {text!r}: too long")
    return v


def show_fatigue(res: dict | None, as_json: bool, path) -> None:
    if shown_plainly(res, as_json, path):
        return
    click.echo(f"{res['cycles_completed']:,} of {res['cycles_planned']:,} loading cycles"
               + (f"; stopped: {res['stopped']}" if res["stopped"] else ""))
    click.echo("   cycles N  p_max kPa        p_min kPa")
    for c in res["characterisations"]:
        click.echo(f"{c['cycle']:11,}  {f(c['p_max_kpa'])} ± {f(c.get('p_max_std_kpa'))}  "
                   f"{f(c['p_min_kpa'])} ± {f(c.get('p_min_std_kpa'))}")
    for q in ("p_max", "p_min"):
        s = res[f"slope_{q}_kpa_per_cycle"]
        click.echo(f"d{q}/dN = " + ("n/a" if s is None else
                                    f"{s[0] * 1e4:+.4f} ± {s[1] * 1e4:.4f} kPa per 10,000 cycles"))
    lo = res["loading"]
    if lo["cycles_logged"]:
        def mean(key, digits):
            return "n/a" if lo[key] is None else f"{lo[key]['mean']:.{digits}f}"

        click.echo(f"loading: plateaus {mean('high_kpa', 2)} / {mean('low_kpa', 2)} kPa, rise "
                   f"{mean('rise_s', 3)} s, fall {mean('fall_s', 3)} s (10-90 %), "
                   f"{lo['missed_plateau']} cycles missed a plateau")
    show_files(path)


@run.command("fatigue", short_help="Cyclic loading with PV characterisations (S3.4, Fig. 2B).")
@run_options
@click.option("--cycles", "loading_cycles", default=50_000, show_default=True,
              type=click.IntRange(1, 10_000_000), help="Loading cycles of the campaign.")
@click.option("--schedule", "schedule_text", default=None,
              help="Loading-cycle counts to characterise at, comma-separated (0 and the last "
                   "are always added) [default: 1,10,100,1000,5000,10000,20000,...,40000 below "
                   "--cycles].")
@click.option("--recovery", "recovery_text", default="1h", show_default=True,
              help="Rest on the measurement branch before each characterisation (s, min, h).")
@click.option("--high", "high_kpa", default=30.0, show_default=True,
              type=click.FloatRange(min=0, min_open=True), help="Trapezoid top, kPa.")
@click.option("--low", "low_kpa", default=0.0, show_default=True,
              type=click.FloatRange(min=0), help="Trapezoid bottom, kPa.")
@click.option("--flank", "flank_s", default=1.0, show_default=True,
              type=click.FloatRange(min=0, min_open=True), help="Rise and fall time, s.")
@click.option("--hold", "hold_s", default=4.0, show_default=True,
              type=click.FloatRange(min=0, min_open=True), help="Each hold (top and bottom), s.")
@click.option("--pv-cycles", default=5, show_default=True, type=click.IntRange(1, 1000),
              help="PV cycles per characterisation.")
@click.option("--rate", "rate_ul_s", default=50.0, show_default=True,
              type=click.FloatRange(min=0, min_open=True), help="PV flow rate, µL/s.")
@click.option("--volume", "volume_ul", default=800.0, show_default=True,
              type=click.FloatRange(min=0, min_open=True), help="PV measurement stroke, µL.")
@click.option("--checkpoint-cycles", default=100, show_default=True,
              type=click.IntRange(1, 100_000),
              help="Loading cycles between checkpoints (a crash re-runs none: logged cycles count).")
def run_fatigue_cmd(loading_cycles, schedule_text, recovery_text, high_kpa, low_kpa, flank_s,
                    hold_s, pv_cycles, rate_ul_s, volume_ul, checkpoint_cycles, **common):
    """Fatigue campaign (S3.4): prime, zero, precondition and characterise at N = 0; then
    load through the valve (a trapezoid --low to --high kPa, --flank s flanks, --hold s holds,
    timed by the DAQ's analog output) and at each scheduled count turn the stopcock to the
    measurement branch, rest --recovery, characterise with --pv-cycles PV cycles, turn back.

    Every loading cycle is summarised in the run file (plateaus, peak, trough, 10-90 % rise and
    fall); the stream of every 1000th is kept. A cycle that misses its plateau by more than
    1 kPa (a burst, a leak), an overpressure or a lost instrument stops the campaign with the
    rig vented. --resume continues at the next cycle: none is lost or counted twice, every
    characterisation is kept. Prints the thresholds against N with their trend;
    `snapbench figure` draws Fig. 2B.

    On the simulated rig the actuator has, unless --sim-actuator says otherwise, the paper's
    viscoelastic shift (0.5 kPa after 1000 cycles) and a drift of -2e-7 per cycle.

    Exit status: 0 done (also a --resume of a finished campaign), 1 stopped by a fault or the
    operator, 2 bad input.
    """
    from ..instruments.config import SimConfig
    from ..protocols.fatigue import FatigueParams

    schedule = ()
    if schedule_text is not None:
        vals = parse_list(schedule_text, "--schedule", "0,1000,5000")
        if any(v != int(v) or v < 0 for v in vals):
            raise BadInput(f"--schedule {schedule_text!r}: cycle counts are whole numbers >= 0")
        schedule = tuple(int(v) for v in vals)
    recovery_s = parse_duration(recovery_text, "--recovery")
    user_actuator = common.get("sim_actuator")

    def params(cfg):
        if cfg.valve.output != "daq":
            raise ValueError('the loading trapezoid is timed by a DAQ analog output: set '
                             'valve.output = "daq" and valve.channel in the rig config (over '
                             "Firmata PWM the host would have to time every step)")
        if high_kpa > cfg.valve.max_kpa:
            raise ValueError(f"--high {high_kpa:g} kPa is above the valve's ceiling "
                             f"{cfg.valve.max_kpa:g} kPa (valve.max_kpa in the rig config)")
        return FatigueParams(volume_ul=volume_ul, rate_ul_s=rate_ul_s, cycles=pv_cycles,
                             loading_cycles=loading_cycles, low_kpa=low_kpa, high_kpa=high_kpa,
                             rise_s=flank_s, fall_s=flank_s, hold_high_s=hold_s,
                             hold_low_s=hold_s, schedule=schedule, recovery_s=recovery_s,
                             checkpoint_cycles=checkpoint_cycles)

    def campaign_actuator(cfg, options, simulated, meta):
        from ..mocks.rig import actuator_from_spec

        if user_actuator or cfg.sim.actuator != SimConfig().actuator or "world" in simulated:
            return options, simulated, meta
        actuator, kw = actuator_from_spec(SIM_ACTUATOR)
        return {**options, "actuator": actuator}, {**simulated, "curve": kw}, meta

    execute("fatigue", params, show_fatigue, sim_extra=campaign_actuator, **common)


SHOW["fatigue"] = show_fatigue
