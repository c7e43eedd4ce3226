"""`snapbench run sweep`: the PV protocol across flow rates (S3.2, Fig. S6)."""

from __future__ import annotations

import click

from .common import SHOW, shown_plainly, num as f, parse_list, run, show_files
from .running import execute, run_options


def show_sweep(res: dict | None, as_json: bool, path) -> None:
    if shown_plainly(res, as_json, path):
        return

    click.echo("rate µL/s  p_max kPa        p_min kPa        ▶ µL    ◀ µL    noise kPa  time s")
    for r in res["flows"]:
        click.echo(f"{r['rate_ul_s']:9.1f}  {f(r['p_max_kpa'])} ± {f(r.get('p_max_std_kpa'))}"
                   f"  {f(r['p_min_kpa'])} ± {f(r.get('p_min_std_kpa'))}  "
                   f"{f(r.get('v_inflation_ul'), 1):>6}  {f(r.get('v_deflation_ul'), 1):>6}  "
                   f"{f(r.get('noise_kpa')):>9}  {f(r.get('duration_s'), 0):>6}")
    for q in ("p_max", "p_min"):
        s = res[f"slope_{q}_kpa_per_ul_s"]
        click.echo(f"d{q}/dQ = " + ("n/a" if s is None else
                                    f"{s[0]:.2e} ± {s[1]:.1e} kPa·s/µL"))
    show_files(path)


@run.command("sweep", short_help="The PV protocol across flow rates (S3.2, Fig. S6).")
@run_options
@click.option("--flows", "flows_text", default="16,30,50,70,90", show_default=True,
              help="Flow rates, µL/s, comma-separated (each in (0, 90]).")
@click.option("--cycles", default=5, show_default=True, type=click.IntRange(1, 10_000),
              help="Measurement cycles at each rate.")
@click.option("--rate", "rate_ul_s", default=50.0, show_default=True,
              type=click.FloatRange(min=0, min_open=True),
              help="Flow rate of the preconditioning, µL/s.")
@click.option("--volume", "volume_ul", default=800.0, show_default=True,
              type=click.FloatRange(min=0, min_open=True), help="Measurement stroke, µL.")
def run_sweep_cmd(flows_text, cycles, rate_ul_s, volume_ul, **common):
    """Flow-rate sweep (S3.2, Fig. S6): prime, zero and precondition once, then --cycles
    cycles at each rate of --flows, a checkpoint after every cycle.

    Prints, per rate, the thresholds with their spread over cycles, the isochoric snap volumes,
    the noise level and the time the rate took, then the slope of p_max and p_min against rate
    with its standard error. `snapbench figure` draws Fig. S6 from the run file.

    Exit status: 0 done, 1 stopped by a fault or the operator (the data so far is kept),
    2 bad input.
    """
    from ..protocols.sweep import SweepParams

    rates = parse_list(flows_text, "--flows", "16,30,50,70,90")
    execute("sweep", lambda cfg: SweepParams(volume_ul=volume_ul, rate_ul_s=rate_ul_s,
                                             cycles=cycles, rates_ul_s=rates),
            show_sweep, **common)


SHOW["sweep"] = show_sweep
