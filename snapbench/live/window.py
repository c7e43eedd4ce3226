"""The live window (pyqtgraph): one run's PV curve, time series, markers and status.

A GUI-thread timer reads the source (the live feed, or a run file followed as it grows) and
redraws only the layers whose data changed or whose view moved. Long series go through
:class:`decimate.Series` (the part in view, two points per pixel column), so a frame costs the
same at 10^3 and 10^6 samples. One view per protocol: PV, sweep and load (curves grouped by
rate or load), fatigue (per-cycle summaries and threshold trends), piano (the supply pressure,
the actuators' thresholds as bands, the keys as bars).
"""

from __future__ import annotations

import time

import numpy as np
import pyqtgraph as pg
from pyqtgraph.Qt import QtCore, QtGui, QtWidgets

from .decimate import Series
from .model import MEASURE, PRECONDITION, RunModel

SYMBOLS = {"▲": "t1", "▼": "t", "▶": "t2", "◀": "t3"}
MARKER_COLOURS = {"▲": "#d62728", "▼": "#1f77b4", "▶": "#ff7f0e", "◀": "#2ca02c"}
CURRENT = pg.mkPen("#111111", width=2)
FADED = pg.mkPen(120, 120, 120, 90, width=1)
PRECOND = pg.mkPen(160, 160, 220, 70, width=1)
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf")
GROUPED = ("sweep", "load", "fatigue")  # protocols whose cycles are grouped by segment


def quiet_qt() -> None:
    """Qt's own chatter (platform-plugin notices) off stderr, unless SNAPBENCH_DEBUG: a
    command says what it has to say in its own lines."""
    import os

    if os.environ.get("SNAPBENCH_DEBUG"):
        return
    QtCore.qInstallMessageHandler(lambda mode, context, message: None)


def _colour(i: int, n: int) -> QtGui.QColor:
    cmap = pg.colormap.get("viridis")
    return cmap.map(0.1 + 0.8 * (i / max(n - 1, 1)), mode="qcolor")


class Trace:
    """A long series drawn as its in-view, decimated part; redrawn when it grew or its view
    moved or resized."""

    def __init__(self, plot: pg.PlotItem, series: Series, pen) -> None:
        self.plot = plot
        self.series = series
        self.item = pg.PlotCurveItem(pen=pen, skipFiniteCheck=True)
        plot.addItem(self.item)
        self._key = None
        self.redraws = 0

    def refresh(self) -> bool:
        s = self.series
        if not len(s):
            return False
        vb = self.plot.getViewBox()
        width = max(int(vb.width()), 100)
        if vb.autoRangeEnabled()[0]:
            x0, x1 = s.extent()  # following the run: all of it
        else:
            (x0, x1), _ = vb.viewRange()
        key = (len(s), round(x0, 9), round(x1, 9), width)
        if key == self._key:
            return False
        self._key = key
        x, y = s.view(x0, x1, width)
        self.item.setData(x, y)
        self.redraws += 1
        return True


class _View:
    """A protocol's plots inside the window's graphics layout."""

    def __init__(self, layout: pg.GraphicsLayoutWidget, model: RunModel) -> None:
        self.layout = layout
        self.model = model
        self.traces: list[Trace] = []
        self._seen: dict[str, int] = {}

    def changed(self, layer: str) -> bool:
        rev = self.model.rev[layer]
        if self._seen.get(layer) == rev:
            return False
        self._seen[layer] = rev
        return True

    def refresh(self) -> int:
        """Redraw what changed; returns how many items were redrawn."""
        return sum(t.refresh() for t in self.traces)


class PVView(_View):
    """PV, sweep and load: the current cycle over the earlier ones (faded, or coloured by
    rate or load), the snap markers, p(t) and V(t)."""

    def __init__(self, layout, model) -> None:
        super().__init__(layout, model)
        self.pv = layout.addPlot(row=0, col=0, rowspan=2, title="PV curve")
        self.pv.setLabel("bottom", "volume ΔV (µL)")
        self.pv.setLabel("left", "pressure p (kPa)")
        self.pv.showGrid(x=True, y=True, alpha=0.2)
        self.legend = self.pv.addLegend(offset=(10, 10))
        self.pt = layout.addPlot(row=0, col=1, title="p(t)")
        self.pt.setLabel("left", "p (kPa)")
        self.vt = layout.addPlot(row=1, col=1, title="V(t)")
        self.vt.setLabel("left", "ΔV (µL)")
        self.vt.setLabel("bottom", "rig time (s)")
        self.vt.setXLink(self.pt)
        self.traces = [Trace(self.pt, model.p_t, pg.mkPen("#1f77b4")),
                       Trace(self.vt, model.v_t, pg.mkPen("#555555"))]
        self.current = pg.PlotCurveItem(pen=CURRENT, skipFiniteCheck=True)
        self.groups: dict[object, pg.PlotCurveItem] = {}
        self.markers = pg.ScatterPlotItem(size=11, pxMode=True)
        self.pv.addItem(self.current)
        self.pv.addItem(self.markers)
        self._done: dict[object, int] = {}  # curves drawn into each group item

    def _group_item(self, group, label: str, pen) -> pg.PlotCurveItem:
        item = self.groups.get(group)
        if item is None:
            item = pg.PlotCurveItem(pen=pen, skipFiniteCheck=True, connect="finite")
            self.groups[group] = item
            self.pv.addItem(item)
            self.current.setZValue(10)
            self.markers.setZValue(11)
            if label:
                self.legend.addItem(item, label)
        return item

    def refresh(self) -> int:
        m = self.model
        n = super().refresh()
        if self.changed("curves"):
            n += self._curves()
        if self.changed("markers"):
            spots = [{"pos": (mk.volume_ul, mk.p_kpa), "symbol": SYMBOLS[mk.symbol],
                      "brush": pg.mkBrush(MARKER_COLOURS[mk.symbol]), "pen": pg.mkPen("k")}
                     for mk in m.markers if mk.phase == MEASURE
                     or (mk.phase, mk.cycle) == m.current()]
            self.markers.setData(spots)
            n += 1
        return n

    def _curves(self) -> int:
        """The current cycle's item every time; a group's item only when a cycle joined it."""
        m = self.model
        cur = m.current()
        if cur is None:
            return 0
        c = m.curves[cur]
        self.current.setData(c.v.view(), c.p.view())
        n = 1
        members: dict[object, list] = {}
        for key in m.order[:-1]:
            phase, cycle = key
            group = ("pre",) if phase == PRECONDITION else ("seg", m.segment_of(cycle))
            members.setdefault(group, []).append(key)
        for group, keys in members.items():
            if self._done.get(group) == len(keys):
                continue
            self._done[group] = len(keys)
            if group == ("pre",):
                item = self._group_item(group, "preconditioning", PRECOND)
            elif m.protocol in GROUPED:  # one colour and legend entry per rate, load or N
                seg = group[1]
                label = m.segments[seg].label if seg < len(m.segments) else f"segment {seg}"
                item = self._group_item(group, label, pg.mkPen(PALETTE[seg % len(PALETTE)],
                                                               width=1.2))
            else:
                item = self._group_item(group, "earlier cycles", FADED)
            v = np.concatenate([np.r_[m.curves[k].v.view(), np.nan] for k in keys])
            p = np.concatenate([np.r_[m.curves[k].p.view(), np.nan] for k in keys])
            item.setData(v, p)
            n += 1
        return n


class FatigueView(PVView):
    """Fatigue: the characterisations' PV curves (coloured by loading count), every loading
    cycle's plateaus and peak against its number, the thresholds against the loading count."""

    def __init__(self, layout, model) -> None:
        _View.__init__(self, layout, model)
        self.pv = layout.addPlot(row=0, col=0, rowspan=2, title="characterisations")
        self.pv.setLabel("bottom", "volume ΔV (µL)")
        self.pv.setLabel("left", "pressure p (kPa)")
        self.legend = self.pv.addLegend(offset=(10, 10))
        self.cyc = layout.addPlot(row=0, col=1, title="loading cycles")
        self.cyc.setLabel("left", "p (kPa)")
        self.cyc.setLabel("bottom", "loading cycle N")
        self.cyc.addLegend(offset=(10, 10))
        self.trend = layout.addPlot(row=1, col=1, title="thresholds")
        self.trend.setLabel("left", "p (kPa)")
        self.trend.setLabel("bottom", "loading cycles before N")
        self.trend.addLegend(offset=(10, 10))
        pens = {"peak_kpa": "#d62728", "high_kpa": "#ff7f0e", "low_kpa": "#1f77b4"}
        self.traces = []
        for k, colour in pens.items():
            t = Trace(self.cyc, model.fatigue[k], pg.mkPen(colour))
            self.cyc.legend.addItem(t.item, k.replace("_kpa", ""))
            self.traces.append(t)
        self.pmax = self.trend.plot(pen=pg.mkPen("#d62728"), symbol="t1", symbolSize=9,
                                    symbolBrush="#d62728", name="p_max ▲")
        self.pmin = self.trend.plot(pen=pg.mkPen("#1f77b4"), symbol="t", symbolSize=9,
                                    symbolBrush="#1f77b4", name="p_min ▼")
        self.current = pg.PlotCurveItem(pen=CURRENT, skipFiniteCheck=True)
        self.groups = {}
        self.markers = pg.ScatterPlotItem(size=11, pxMode=True)
        self.pv.addItem(self.current)
        self.pv.addItem(self.markers)
        self._done = {}

    def refresh(self) -> int:
        n = super().refresh()
        if self.changed("fatigue"):
            tr = self.model.trend
            for item, j in ((self.pmax, 1), (self.pmin, 2)):
                pts = [(x[0], x[j]) for x in tr if x[j] is not None]
                item.setData([a for a, _ in pts], [b for _, b in pts])
            n += 1
        return n


class PianoView(_View):
    """Piano: the supply pressure with every actuator's p_max and p_min as bands (± k sigma
    of their characterisation), and each key's contact as a coloured bar in its lane."""

    def __init__(self, layout, model) -> None:
        super().__init__(layout, model)
        self.pt = layout.addPlot(row=0, col=0, title="supply pressure")
        self.pt.setLabel("left", "p (kPa)")
        self.keys = layout.addPlot(row=1, col=0, title="keys")
        self.keys.setLabel("bottom", "rig time (s)")
        self.keys.setXLink(self.pt)
        self.keys.getViewBox().setMouseEnabled(y=False)
        layout.ci.layout.setRowStretchFactor(0, 3)
        self.traces = [Trace(self.pt, model.p_t, pg.mkPen("#1f77b4", width=1.5))]
        self.setpoint = pg.PlotCurveItem(pen=pg.mkPen(80, 80, 80, 160, style=QtCore.Qt.PenStyle.DashLine),
                                         stepMode=None)
        self.pt.addItem(self.setpoint)
        self.bars: dict[str, pg.BarGraphItem] = {}
        self.notes: list[str] = []
        self._bands = False

    def _build_bands(self) -> None:
        params = self.model.info.get("params") or {}
        th = params.get("thresholds") or {}
        k = float(params.get("k_sigma", 3.0))
        notes = sorted(th, key=lambda n: th[n].get("p_max_kpa", 0.0))
        self.notes = notes
        for i, note in enumerate(notes):
            c = _colour(i, len(notes))
            t = th[note]
            for key, style in (("p_max_kpa", QtCore.Qt.PenStyle.SolidLine),
                               ("p_min_kpa", QtCore.Qt.PenStyle.DashLine)):
                p = float(t.get(key, np.nan))
                s = float(t.get(key.replace("_kpa", "_std_kpa"), 0.0) or 0.0)
                fill = QtGui.QColor(c)
                fill.setAlpha(45)
                band = pg.LinearRegionItem((p - k * s, p + k * s), orientation="horizontal",
                                           movable=False, brush=fill, pen=pg.mkPen(c, style=style))
                self.pt.addItem(band)
                if key == "p_max_kpa":
                    label = pg.TextItem(note, color=c, anchor=(0, 1))
                    label.setPos(0, p)
                    self.pt.addItem(label)
        ax = self.keys.getAxis("left")
        ax.setTicks([[(i, n) for i, n in enumerate(notes)]])
        self.keys.setYRange(-0.7, len(notes) - 0.3)
        self._bands = True

    def refresh(self) -> int:
        m = self.model
        n = super().refresh()
        if not self._bands and m.info:
            self._build_bands()
        if self.changed("piano"):
            if m.steps:
                t = [s[0] for s in m.steps] + [m.t_now]
                y = [s[2] for s in m.steps]
                self.setpoint.setData(np.repeat(t, 2)[1:-1], np.repeat(y, 2))
            for i, note in enumerate(self.notes or sorted(m.keys)):
                bars = m.keys.get(note, [])
                if not bars:
                    continue
                x0 = np.array([b[0] for b in bars])
                x1 = np.array([b[1] if b[1] == b[1] else m.t_now for b in bars])
                item = self.bars.get(note)
                c = _colour(i, max(len(self.notes), 1))
                if item is None:
                    item = pg.BarGraphItem(x0=x0, x1=x1, y=np.full(x0.size, i), height=0.7,
                                           brush=c, pen=pg.mkPen(None))
                    self.bars[note] = item
                    self.keys.addItem(item)
                else:
                    item.setOpts(x0=x0, x1=x1, y=np.full(x0.size, i), height=0.7)
                n += 1
        return n


VIEWS = {"pv": PVView, "sweep": PVView, "load": PVView, "fatigue": FatigueView,
         "piano": PianoView, "import": PVView}


class LiveWindow(QtWidgets.QMainWindow):
    """The window on one run. ``source`` has ``read() -> (rows, events)``, ``finished``,
    ``lost`` and, for a live run, ``command(name)`` (else None: a viewer has no buttons)."""

    def __init__(self, source, *, interval_ms: int = 40, title: str = "snapbench live",
                 confirm_abort: bool = True) -> None:
        super().__init__()
        self.source = source
        self.model = RunModel()
        self.view: _View | None = None
        self.confirm_abort = confirm_abort
        self.frames = 0
        self.redraws = 0
        self.stall_s = 0.0  # a test's stand-in for a frozen GUI thread (see stall())
        self.setWindowTitle(title)
        self.resize(1200, 700)
        central = QtWidgets.QWidget()
        box = QtWidgets.QVBoxLayout(central)
        top = QtWidgets.QHBoxLayout()
        self.status = QtWidgets.QLabel("waiting for the run…")
        self.status.setWordWrap(True)
        top.addWidget(self.status, 1)
        self.buttons = {}
        live = getattr(source, "command", None) is not None
        for name in ("pause", "resume", "abort"):
            b = QtWidgets.QPushButton(name.capitalize())
            b.clicked.connect(lambda _=False, n=name: self.request(n))
            b.setVisible(live)
            top.addWidget(b)
            self.buttons[name] = b
        self.buttons["resume"].setEnabled(False)
        box.addLayout(top)
        self.graphics = pg.GraphicsLayoutWidget()
        self.graphics.setBackground("w")
        box.addWidget(self.graphics, 1)
        self.setCentralWidget(central)
        self.timer = QtCore.QTimer(self)
        self.timer.timeout.connect(self.tick)
        self.timer.start(interval_ms)
        self._requested = None

    def request(self, name: str) -> None:
        """A button: leave the command for the engine (it acts at its next step)."""
        if name == "abort" and self.confirm_abort:
            sure = QtWidgets.QMessageBox.question(
                self, "Abort the run?", "Stop the run now and leave the rig safe? The data so "
                "far stays in the run file, and the run can be resumed.")
            if sure != QtWidgets.QMessageBox.StandardButton.Yes:
                return
        self.source.command(name)
        self._requested = name
        self.status.setText(self.model.status() + f" · {name} requested")

    def tick(self) -> None:
        """One frame: take what arrived, redraw what changed."""
        if self.stall_s:
            end = time.perf_counter() + self.stall_s
            self.stall_s = 0.0
            while time.perf_counter() < end:  # busy: holds this process's GIL
                pass
        rows, events = self.source.read()
        if rows.size or events:
            self.model.ingest(rows, events)
        if self.view is None and self.model.protocol:
            cls = VIEWS.get(self.model.protocol, PVView)
            self.view = cls(self.graphics, self.model)
        if self.view is not None:
            self.redraws += self.view.refresh()
        m = self.model
        if m.rev["status"] != getattr(self, "_status_rev", None):
            self._status_rev = m.rev["status"]
            text = m.status()
            lost = getattr(self.source, "lost", 0)
            if lost:
                text += f" · the window missed {lost:,} rows (the run file has them)"
            self.status.setText(text)
            paused = m.state == "paused"
            self.buttons["pause"].setEnabled(m.state == "running")
            self.buttons["resume"].setEnabled(paused)
            self.buttons["abort"].setEnabled(m.state in ("running", "paused"))
        if self.source.finished and not rows.size and not events:
            for b in self.buttons.values():
                b.setEnabled(False)
        self.frames += 1

    def stall(self, seconds: float) -> None:
        """Freeze the GUI thread for ``seconds`` at the next frame (isolation tests)."""
        self.stall_s = float(seconds)

    def closeEvent(self, ev) -> None:  # noqa: N802 - Qt's name
        self.timer.stop()
        closed = getattr(self.source, "closed", None)
        if closed is not None:
            closed()
        super().closeEvent(ev)
