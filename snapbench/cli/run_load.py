"""`snapbench run load`: PV cycles under a weight on the lever (S3.3, Fig. S7)."""

from __future__ import annotations

import json

import click

from .common import SHOW, shown_plainly, BadInput, num as f, parse_list, run, show_files
from .running import execute, run_options

MASS_UNITS = {"g": 1.0, "kg": 1000.0, "mg": 1e-3}


def parse_masses(text: str) -> tuple[float, ...]:
    """``"0,20,50,100g"`` or ``"0g,0.1kg"`` -> grams; a unit on the last item applies to the
    items without one."""
    import re

    items = [x.strip() for x in (text or "").split(",")]
    if not any(items):
        raise BadInput("--masses is empty: give comma-separated masses, e.g. 0,20,50,100g")
    tail = re.fullmatch(r".*?([a-zA-Z]+)", items[-1])
    default = tail.group(1).lower() if tail else "g"
    out = []
    for x in items:
        m = re.fullmatch(r"([-+0-9.eE]+)\s*([a-zA-Z]*)", x)
        unit = (m.group(2).lower() if m else "") or default
        if not m or unit not in MASS_UNITS:
            raise BadInput(f"--masses {text!r}: {x!r} is not a mass (e.g. 20g, 0.1kg)")
        (v,) = parse_list(m.group(1), "--masses", "0,20,50,100g")
        if v < 0:
            raise BadInput(f"--masses {text!r}: {x!r} is negative; masses are >= 0 g")
        out.append(v * MASS_UNITS[unit])
    return tuple(out)


def show_load(res: dict | None, as_json: bool, path) -> None:
    if shown_plainly(res, as_json, path):
        return

    click.echo("mass g   F_y N   p_max kPa        p_min kPa")
    for r in res["loads"]:
        click.echo(f"{r['mass_g']:6.1f}  {r['f_y_n']:6.3f}   {f(r['p_max_kpa'])} ± "
                   f"{f(r.get('p_max_std_kpa'))}  {f(r['p_min_kpa'])} ± {f(r.get('p_min_std_kpa'))}")
    for q in ("dpmax", "dpmin"):
        s = res[f"{q}_dfy_kpa_per_n"]
        meas = "n/a" if s["measured"] is None else f"{s['measured'][0]:.3f} ± {s['measured'][1]:.3f}"
        click.echo(f"{q}/dF_y: measured {meas} kPa/N, first-order model (S5.3) {f(s['model'])} kPa/N")
    show_files(path)


def _apex_file(path: str) -> dict:
    from ..errors import read_text

    try:
        data = json.loads(read_text(path, "apex curve (JSON)", limit=16 << 20))
    except ValueError as e:
        raise BadInput(f"--apex {path}: not JSON ({e})") from None
    ok = isinstance(data, dict) and all(
        isinstance(data.get(b), dict) and len(data[b].get("volume_ul", [])) ==
        len(data[b].get("y_mm", [])) > 2 for b in ("inflation", "deflation"))
    if not ok:
        raise BadInput(f"--apex {path}: expected {{\"inflation\": {{\"volume_ul\": [...], "
                       "\"y_mm\": [...]}, \"deflation\": {...}} (docs/run-format.md)")
    return {**data, "source": str(path)}


@run.command("load", short_help="PV cycles under an apex load on a lever (S3.3, Fig. S7).")
@run_options
@click.option("--masses", "masses_text", default="0,20,50,100g", show_default=True,
              help="Weights on the lever, comma-separated (g or kg; 0 = unloaded).")
@click.option("--cycles", default=5, show_default=True, type=click.IntRange(1, 10_000),
              help="Measurement cycles per load.")
@click.option("--rate", "rate_ul_s", default=50.0, show_default=True,
              type=click.FloatRange(min=0, min_open=True), help="Flow rate, µL/s.")
@click.option("--volume", "volume_ul", default=800.0, show_default=True,
              type=click.FloatRange(min=0, min_open=True), help="Measurement stroke, µL.")
@click.option("--apex", "apex_file", type=click.Path(dir_okay=False),
              help="Apex height along the unloaded curve (JSON), for the first-order model; "
                   "the simulated rig supplies its own.")
def run_load_cmd(masses_text, cycles, rate_ul_s, volume_ul, apex_file, **common):
    """External-load test (S3.3 steps 8-12): prime, zero and precondition unloaded, then for
    each mass the operator places the weight, and before every cycle relieves the peg.

    F_y = m g weight_arm / peg_arm from the rig config's [lever] (120 mm each by default).
    Prints p_max and p_min under each load and dp/dF_y measured (weighted fit, standard error)
    beside the first-order model of S5.3, dy/dV of the unloaded curve at each threshold.

    Exit status: 0 done, 1 stopped by a fault or the operator, 2 bad input.
    """
    from ..protocols.load import LoadParams

    masses = parse_masses(masses_text)
    apex = _apex_file(apex_file) if apex_file else None

    def params(cfg):
        return LoadParams(volume_ul=volume_ul, rate_ul_s=rate_ul_s, cycles=cycles,
                          masses_g=masses, forces_n=tuple(cfg.lever.force_n(m) for m in masses))

    def with_apex(cfg, options, simulated, meta):
        from ..mocks.rig import SimRig

        return options, simulated, {**meta, "apex": apex or SimRig.apex_of(options["actuator"])}

    execute("load", params, show_load, sim_extra=with_apex,
            meta_extra={"apex": apex} if apex else None, **common)


SHOW["load"] = show_load
