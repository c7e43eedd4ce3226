"""The live window's process: ``python -m snapbench.live.app FEED``.

Opens the window on the feed a run writes (:mod:`launch` starts it). Where nobody can see it
(Qt's offscreen platform) it ends by itself once the run has ended and everything is drawn;
``SNAPBENCH_LIVE_SNAPSHOT=PATH`` saves the last frame as a PNG first, and
``SNAPBENCH_LIVE_STALL=SECONDS[@AFTER]`` freezes its GUI thread that long once, AFTER
seconds (default 1) after it opened (both for tests and benchmarks).
"""

from __future__ import annotations

import os
import sys


def main(argv: list[str]) -> int:
    from .feed import FeedReader

    if hasattr(os, "nice"):
        # the run's process comes first for the CPU too: a window busy drawing (or frozen in
        # a loop) yields its core to the acquisition on a two-core machine
        try:
            os.nice(10)
        except OSError:
            pass
    if len(argv) != 1:
        print("usage: python -m snapbench.live.app FEED", file=sys.stderr)
        return 2
    try:
        reader = FeedReader(argv[0])
    except (OSError, ValueError) as e:
        print(f"live: cannot open the feed ({e})", file=sys.stderr)
        return 2
    try:  # both ends have it mapped now: a killed run leaves nothing in /dev/shm
        os.unlink(argv[0])
    except OSError:
        pass
    try:
        import pyqtgraph as pg
        from pyqtgraph.Qt import QtCore

        from .sources import LiveSource
        from .window import LiveWindow, quiet_qt

        quiet_qt()
        app = pg.mkQApp("snapbench live")
        win = LiveWindow(LiveSource(reader), title="snapbench live")
    except Exception as e:  # noqa: BLE001 - any reason the window cannot open is reported
        reader.set_viewer("failed", f"{type(e).__name__}: {e}")
        return 1
    win.show()
    reader.set_viewer("showing")
    parent = os.getppid()
    offscreen = app.platformName() in ("offscreen", "minimal")
    snapshot = os.environ.get("SNAPBENCH_LIVE_SNAPSHOT")
    stall, _, after = os.environ.get("SNAPBENCH_LIVE_STALL", "").partition("@")
    if stall:
        QtCore.QTimer.singleShot(int(1000 * float(after or 1)), lambda: win.stall(float(stall)))
    idle = [0]

    def watch() -> None:
        gone = os.getppid() != parent
        if reader.finished or gone:
            idle[0] += 1
        if idle[0] >= 3:  # three looks after the end: the last rows are drawn
            if gone and not reader.finished:
                win.status.setText(win.status.text() + " · the run's process has gone")
            if snapshot:
                win.grab().save(snapshot)
            if offscreen:
                app.quit()
            watcher.stop()

    watcher = QtCore.QTimer()
    watcher.timeout.connect(watch)
    watcher.start(200)
    code = app.exec()
    reader.set_viewer("closed")
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
