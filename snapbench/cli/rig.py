"""`snapbench rig check`: every instrument of a rig config, connected and read once."""

from __future__ import annotations

import sys

import click

from .common import BadInput, cli


@cli.group()
def rig() -> None:
    """The bench: check the instruments of a rig config."""


@rig.command("check", short_help="Connect every instrument and read each once.")
@click.option("--rig", "rig_file", type=click.Path(dir_okay=False),
              help="Rig config TOML; default the built-in simulated rig.")
def rig_check(rig_file):
    """Connect every instrument and read each once: one line per instrument, OK, FAIL, or SIM
    for a simulated one (the built-in rig, a simulated DAQ). Exit status 1 if any failed."""
    from ..instruments.config import ConfigError, load
    from ..instruments.rig import check
    from ..protocols.preparation import sim_setup

    try:
        cfg = load(rig_file)
    except ConfigError as e:
        raise BadInput(str(e)) from None
    sim_options, _ = sim_setup(cfg, None, ())  # the [sim] section, checked before connecting
    rows = check(cfg, sim_options=sim_options)
    width = max(len(row.name) for row in rows)
    for row in rows:
        status = "FAIL" if not row.ok else "SIM " if row.simulated else "OK  "
        click.echo(f"{row.name:<{width}}  {status}  {row.message}")
    if not all(row.ok for row in rows):
        sys.exit(1)
