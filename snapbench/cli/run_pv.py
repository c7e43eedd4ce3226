"""`snapbench run pv`: PV characterisation (S3.2)."""

from __future__ import annotations

import click

from .common import print_analysis, run
from .running import execute, run_options


@run.command("pv", short_help="PV characterisation (S3.2) on a rig.")
@run_options
@click.option("--cycles", default=5, show_default=True, type=click.IntRange(1, 10_000))
@click.option("--rate", "rate_ul_s", default=50.0, show_default=True,
              type=click.FloatRange(min=0, min_open=True),
              help="Flow rate, µL/s (16-90 on the paper's rig).")
@click.option("--volume", "volume_ul", default=None,
              type=click.FloatRange(min=0, min_open=True),
              help="Measurement stroke, µL (preconditioning goes 50 % beyond); default 800, "
                   "or 30 % past the snap of an actuator built from --world.")
def run_pv_cmd(cycles, rate_ul_s, volume_ul, **common):
    """PV characterisation (S3.2): prime, zero, precondition, then N cycles step by step.

    Writes one HDF5 run file (docs/run-format.md), sealed at every cycle, prints the thresholds
    with their spread and the command to reanalyse the file. Every cycle's volume balance is
    checked (a leak stops the run) and so is the valve's venting. Ctrl-C pauses at the next
    checkpoint, twice aborts safely; a crashed or stopped run continues with --resume.

    Exit status: 0 done (also a --resume of a finished run), 1 stopped by a fault or the
    operator (the reason in one line; the data so far is kept), 2 bad input.
    """
    from ..protocols.pv import PVParams

    execute("pv", lambda cfg: PVParams(volume_ul=volume_ul, rate_ul_s=rate_ul_s, cycles=cycles),
            print_analysis, **common)
