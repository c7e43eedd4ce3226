"""`snapbench view RUN.h5`: the live window on a run file, finished or still being written."""

from __future__ import annotations

import os

import click

from .common import BadInput, cli, writable_file


@cli.command("view", short_help="The live window on a run file (also one still being written).")
@click.argument("path", type=click.Path(dir_okay=False))
@click.option("--snapshot", type=click.Path(dir_okay=False),
              help="Save the window as a PNG once everything is read, and exit (works without "
                   "a display).")
@click.option("--size", default="1200x700", show_default=True,
              help="Window size WIDTHxHEIGHT in pixels.")
def view_cmd(path, snapshot, size):
    """Open the live window on a run file: the same views as `run ... --live` (PV, sweep and
    load curves, fatigue summaries and trends, the piano's pressure, bands and keys).

    A run that another process is still writing is followed as it grows (the file is
    read as a SWMR reader, only the new rows each time), until it ends. The window is closed
    by the user; with --snapshot it saves one PNG when the file is read to its end (or when a
    run still being written ends) and exits, as an offscreen window (QT_QPA_PLATFORM=offscreen)
    does without saving.

    Exit status: 0 done, 2 not a run file or no display (use --snapshot).
    """
    from ..live.launch import display_problem

    try:
        w, h = (int(x) for x in size.lower().split("x"))
        if not (200 <= w <= 8000 and 150 <= h <= 8000):
            raise ValueError
    except ValueError:
        raise BadInput(f"--size {size!r}: give WIDTHxHEIGHT in pixels, e.g. 1200x700 "
                       "(200-8000 by 150-8000)") from None
    if snapshot:
        writable_file(snapshot, "--snapshot", (".png",))
    from ..live.sources import FileSource

    source = FileSource(path)  # RunFileError (exit 2) for anything that is not a run file
    problem = display_problem()
    if problem:
        if not snapshot:
            source.close()
            raise BadInput(f"{problem}: cannot open a window here; --snapshot FILE.png saves "
                           "the view instead")
        os.environ["QT_QPA_PLATFORM"] = "offscreen"
    import pyqtgraph as pg
    from pyqtgraph.Qt import QtCore

    from ..live.window import LiveWindow, quiet_qt

    quiet_qt()
    app = pg.mkQApp("snapbench view")
    win = LiveWindow(source, title=f"snapbench view {path}")
    win.resize(w, h)
    win.show()
    if snapshot or app.platformName() in ("offscreen", "minimal"):
        # nobody can close an offscreen window: it ends once the file is read to its end
        done = [0]

        def watch():
            if source.finished:
                done[0] += 1
            if done[0] >= 3:
                if snapshot:
                    win.grab().save(snapshot)
                app.quit()

        timer = QtCore.QTimer()
        timer.timeout.connect(watch)
        timer.start(100)
    app.exec()
    source.close()
    if source.error:
        click.echo(source.error, err=True)
    if snapshot:
        click.echo(f"view: {snapshot}")
