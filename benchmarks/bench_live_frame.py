"""Live window frame cost with 10^6 points in view: ours against a naive full setData.

One p(t) plot, 10^6 samples already in it and 1,000 more arriving per frame (a 250 Hz stream
at 4 frames/s would be slower). A frame is: take the new rows, update the plot, paint it
(``grab()`` renders the whole widget, offscreen). Three ways, side by side in one run:

* ours: :class:`snapbench.live.window.Trace` (bisection to the view, block min/max summaries,
  two points per pixel column);
* pyqtgraph's own: a PlotDataItem with ``setClipToView(True)`` and
  ``setDownsampling(auto=True, method="peak")``, given the whole arrays each frame;
* naive: ``PlotCurveItem.setData`` with every point, each frame;
* paint only: the floor, the widget painted with nothing updated.

    QT_QPA_PLATFORM=offscreen ./dev bench bench_live_frame
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import numpy as np  # noqa: E402
import pyqtgraph as pg  # noqa: E402

from snapbench.live.decimate import Series  # noqa: E402
from snapbench.live.window import Trace, quiet_qt  # noqa: E402

N = 1_000_000
NEW = 1_000
FRAMES = 30


def data(n: int):
    rng = np.random.default_rng(5)
    t = np.arange(n) / 250.0
    p = 15 + 10 * np.sin(t / 3) + rng.normal(0, 0.3, n)
    return t, p


def frame_loop(kind: str, t, p) -> list[float]:
    w = pg.PlotWidget()
    w.resize(1200, 500)
    w.show()
    plot = w.getPlotItem()
    n0 = N
    s = Series()
    s.extend(t[:n0], p[:n0])
    if kind in ("ours", "paint only"):
        tr = Trace(plot, s, pg.mkPen("b"))
        tr.refresh()
    elif kind == "pyqtgraph":
        item = plot.plot(pen=pg.mkPen("b"))
        item.setClipToView(True)
        item.setDownsampling(auto=True, method="peak")
        item.setSkipFiniteCheck(True)
    else:
        item = pg.PlotCurveItem(pen=pg.mkPen("b"), skipFiniteCheck=True)
        plot.addItem(item)
    pg.mkQApp().processEvents()
    times = []
    n = n0
    for f in range(FRAMES + 2):
        a, b = n, n + NEW
        t0 = time.perf_counter()
        if kind == "ours":
            s.extend(t[a:b], p[a:b])
            tr.refresh()
        elif kind == "paint only":
            pass  # the floor: the same widget painted with nothing changed
        else:
            item.setData(t[:b], p[:b])
        w.grab()  # paint the frame
        times.append(time.perf_counter() - t0)
        n = b
    w.close()
    return times[2:]  # the first frames warm caches up


def main() -> None:
    quiet_qt()
    pg.mkQApp()
    t, p = data(N + NEW * (FRAMES + 2))
    print(f"# one frame with {N:,} points in view (+{NEW:,} new per frame), 1200x500 px, "
          f"{FRAMES} frames each, median and max")
    print("| way | median ms | max ms | vs ours |")
    print("|---|---|---|---|")
    res = {k: frame_loop(k, t, p) for k in ("ours", "pyqtgraph", "naive", "paint only")}
    base = float(np.median(res["ours"]))
    for k, v in res.items():
        med = float(np.median(v))
        print(f"| {k} | {1e3 * med:.2f} | {1e3 * max(v):.2f} | {med / base:.1f}x |")
    ok = float(np.median(res["ours"])) <= 0.016
    print(f"\nours within the 16 ms frame budget: {'yes' if ok else 'NO'}")


if __name__ == "__main__":
    main()
