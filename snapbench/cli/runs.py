"""`snapbench runs`: run files as a collection: rewrite them for every HDF5 reader."""

from __future__ import annotations

import click

from .common import BadInput, cli


@cli.group(short_help="Run files as a collection: rewrite old files for any HDF5 reader.")
def runs() -> None:
    """Run files as a collection."""


@runs.command("rewrite", short_help="Rewrite run files so that HDF5 1.10 readers open them.")
@click.argument("paths", nargs=-1, required=True, type=click.Path(dir_okay=False))
def runs_rewrite(paths):
    """Rewrite each closed run file in place in the format every HDF5 reader opens (HDF5 1.10
    and later: Debian's h5dump, MATLAB, HDFView, older h5py). snapbench before this release
    wrote with the newest encodings of the HDF5 its h5py bundled, which 1.10 cannot read.
    Every row, seal and attribute is kept as stored; the original stays beside it as
    RUN.orig.h5. A run still being written, or crashed, is refused: its resume rewrites it."""
    from ..records.runfile import RunFileError, rewrite

    for path in paths:
        try:
            keep = rewrite(path)
        except RunFileError as e:
            raise BadInput(str(e)) from None
        click.echo(f"{path}: rewritten for HDF5 1.10 and later (the original: {keep})")
