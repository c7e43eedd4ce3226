"""What the live window shows, built from the engine's events (live) or a run file (viewer).

Pure: rows and events in, plot data and status out; no Qt. Each layer (the PV curves, the
time series, the markers, the fatigue summaries, the piano's keys) has a revision number that
moves only when its data changed, so the window redraws only what changed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..analysis.thresholds import AnalysisError, analyze

from .decimate import Growing, Series

PRECONDITION, MEASURE, STREAM = 1, 0, 2
# marker symbols: isobaric and isochoric snaps on loading and unloading (Fig. 2A, 3A)
MARKERS = {("loading", "isobaric"): "▲", ("unloading", "isobaric"): "▼",
           ("loading", "isochoric"): "▶", ("unloading", "isochoric"): "◀"}


@dataclass
class Curve:
    """One PV cycle: its rows in order (volume µL, pressure kPa)."""

    phase: int
    cycle: int
    v: Growing = field(default_factory=lambda: Growing(256))
    p: Growing = field(default_factory=lambda: Growing(256))


@dataclass
class Marker:
    symbol: str  # one of MARKERS' values
    volume_ul: float
    p_kpa: float
    phase: int
    cycle: int


@dataclass
class Segment:
    index: int
    first_cycle: int
    cycles: int
    label: str


class RunModel:
    """Everything a view of one run needs, updated by :meth:`ingest`."""

    def __init__(self) -> None:
        self.info: dict = {}
        self.protocol = ""
        self.p_t = Series()  # every pressure row against time (steps and the stream)
        self.v_t = Series()  # the syringe's volume against time (steps only)
        self.curves: dict[tuple[int, int], Curve] = {}
        self.order: list[tuple[int, int]] = []  # curves in the order they began
        self.markers: list[Marker] = []
        self.segments: list[Segment] = []
        # fatigue: per loading cycle, and thresholds per characterisation
        self.fatigue = {k: Series() for k in ("peak_kpa", "high_kpa", "low_kpa")}
        self.trend: list[tuple[int, float | None, float | None]] = []
        self.planned_cycles = 0
        self.loaded = 0
        # piano
        self.steps: list[tuple[float, int, float]] = []  # (t, step, kPa)
        self.keys: dict[str, list[list[float]]] = {}  # note -> [t_press, t_release or nan]
        # status
        self.state = "waiting"  # running, paused, finished, aborted, fault
        self.stage = ""
        self.message = ""
        self.phase = None
        self.cycle = None
        self.stroke = None
        self.stroke_volume = None
        self.rate_ul_s = None
        self.t_now = 0.0
        self.measured_steps = 0
        self._step_dt = Growing(64)
        self._last_t = None
        self._first_measured = None
        self.rev = {k: 0 for k in ("curves", "series", "markers", "fatigue", "piano", "status")}
        self.lost = 0

    # --- input ------------------------------------------------------------------------------

    def ingest(self, rows: np.ndarray, events: list[dict]) -> None:
        """Rows (k, 6: t, volume, p, cycle, phase, stroke) and events, each oldest first."""
        if rows.size:
            self._rows(rows)
        for ev in events:
            self._event(ev)

    def _rows(self, rows: np.ndarray) -> None:
        t, v, p = rows[:, 0], rows[:, 1], rows[:, 2]
        cyc, ph = rows[:, 3].astype(int), rows[:, 4].astype(int)
        if self._last_t is not None and t[0] < self._last_t:
            keep = t >= self._last_t  # a resume's superseded tail arrives again: skip it
            rows, t, v, p, cyc, ph = rows[keep], t[keep], v[keep], p[keep], cyc[keep], ph[keep]
            if not rows.size:
                return
        self._last_t = float(t[-1])
        self.t_now = max(self.t_now, self._last_t)
        self.p_t.extend(t, p)
        steps = ph != STREAM
        if steps.any():
            self.v_t.extend(t[steps], v[steps])
            # per cycle, in order: runs of equal (phase, cycle)
            keys = ph[steps] * 1_000_000 + cyc[steps]
            cut = np.flatnonzero(np.diff(keys)) + 1
            tv, vv, pv = t[steps], v[steps], p[steps]
            for a, b in zip(np.r_[0, cut], np.r_[cut, keys.size]):
                key = (int(ph[steps][a]), int(cyc[steps][a]))
                c = self.curves.get(key)
                if c is None:
                    c = self.curves[key] = Curve(*key)
                    self.order.append(key)
                c.v.extend(vv[a:b])
                c.p.extend(pv[a:b])
            measured = ph[steps] == MEASURE
            n = int(measured.sum())
            if n:
                if self._first_measured is None:
                    self._first_measured = int(cyc[steps][measured][0])
                self.measured_steps += n
                if tv.size > 1:
                    self._step_dt.extend(np.diff(tv[-min(tv.size, 32):]))
            self.rev["curves"] += 1
        self.rev["series"] += 1
        self.rev["status"] += 1

    def _event(self, ev: dict) -> None:
        kind = ev.get("type")
        t = ev.get("t_s")
        if isinstance(t, (int, float)):
            self.t_now = max(self.t_now, float(t))
        self.rev["status"] += 1
        if kind == "run":
            self.info = ev
            self.protocol = str(ev.get("protocol", ""))
            self.state = "running"
            params = ev.get("params") or {}
            if self.protocol == "piano":
                self.rev["piano"] += 1
            self.planned_cycles = int(params.get("loading_cycles", 0) or 0)
        elif kind == "stroke_start":
            self.phase = ev.get("phase")
            self.cycle = ev.get("cycle")
            self.stroke = ev.get("stroke")
            self.stroke_volume = ev.get("volume_ul")
            self.rate_ul_s = ev.get("rate_ul_s", self.rate_ul_s)
            self.stage = "preconditioning" if self.phase == PRECONDITION else "measurement"
        elif kind == "stroke_end":
            self._place_markers(int(ev.get("phase", 0)), int(ev.get("cycle", 0)))
        elif kind == "segment":
            label = _segment_label(ev)
            self.segments.append(Segment(int(ev.get("segment", len(self.segments))),
                                         int(ev.get("first_cycle", 0)),
                                         int(ev.get("cycles", 0)), label))
            self.rev["curves"] += 1
        elif kind == "cycles":
            c = np.asarray(ev.get("cycle", []), float)
            if c.size and (not len(self.fatigue["peak_kpa"])
                           or c[0] > self.fatigue["peak_kpa"].x.view()[-1]):
                for k in self.fatigue:
                    self.fatigue[k].extend(c + 1, np.asarray(ev.get(k, []), float))
                self.loaded = int(c[-1]) + 1
                self.rev["fatigue"] += 1
        elif kind == "loading":
            self.stage = "loading"
        elif kind == "loading_progress":
            self.loaded = max(self.loaded, int(ev.get("cycle", 0)))
            self.planned_cycles = int(ev.get("planned") or self.planned_cycles)
            self.stage = "loading"
        elif kind == "campaign":
            self.stage = str(ev.get("stage", ""))
        elif kind == "step":
            self.steps.append((float(t), int(ev.get("step", 0)), float(ev.get("kpa", 0.0))))
            self.stage = "performance"
            self.rev["piano"] += 1
        elif kind == "key":
            note = str(ev.get("note"))
            bars = self.keys.setdefault(note, [])
            if ev.get("edge") == "press":
                bars.append([float(t), np.nan])
            elif bars and np.isnan(bars[-1][1]):
                bars[-1][1] = float(t)
            self.rev["piano"] += 1
        elif kind == "pause":
            self.state = "paused"
        elif kind == "resume":
            self.state = "running"
        elif kind in ("abort", "fault"):
            self.state = "aborted" if kind == "abort" else "fault"
            self.message = str(ev.get("reason") or f"{ev.get('instrument')}: {ev.get('what')}")
        elif kind == "prompt":
            self.message = f"prompt: {ev.get('text', '')}"
        elif kind == "answer":
            self.message = ""
        elif kind == "safe":  # the engine's last word, however the run ended
            if self.state not in ("aborted", "fault"):
                self.state = "finished"
            self._trend_update()

    # --- analysis as the run goes -----------------------------------------------------------

    def _place_markers(self, phase: int, cycle: int) -> None:
        """The snaps of the cycle whose stroke just ended (pure analysis of its rows)."""
        c = self.curves.get((phase, cycle))
        if c is None or c.v.n < 10:
            return
        try:
            res = analyze(c.v.view(), c.p.view(), events=True)
        except (AnalysisError, ValueError):
            return
        self.markers = [m for m in self.markers if (m.phase, m.cycle) != (phase, cycle)]
        for s in res.get("strokes", []):
            for e in s["events"]:
                sym = MARKERS.get((s["direction"], e["kind"]))
                if sym and e["pressure_kpa"] is not None and e["volume_ul"] is not None:
                    self.markers.append(Marker(sym, float(e["volume_ul"]),
                                               float(e["pressure_kpa"]), phase, cycle))
        self.rev["markers"] += 1
        if phase == MEASURE:
            self._trend_update()

    def _trend_update(self) -> None:
        """Fatigue: each characterisation's mean thresholds against its loading count."""
        if self.protocol != "fatigue":
            return
        trend = []
        for seg in self.segments:
            n = _int_label(seg.label)
            if n is None:
                continue
            pm, pn = [], []
            for m in self.markers:
                if m.phase == MEASURE and seg.first_cycle <= m.cycle < seg.first_cycle + seg.cycles:
                    (pm if m.symbol == "▲" else pn if m.symbol == "▼" else []).append(m.p_kpa)
            if pm or pn:
                trend.append((n, float(np.mean(pm)) if pm else None,
                              float(np.mean(pn)) if pn else None))
        if trend != self.trend:
            self.trend = trend
            self.rev["fatigue"] += 1

    # --- output -----------------------------------------------------------------------------

    def segment_of(self, cycle: int) -> int:
        """The index of the segment (rate, load, characterisation) a measurement cycle is in."""
        for s in reversed(self.segments):
            if s.first_cycle <= cycle < s.first_cycle + max(s.cycles, 1):
                return s.index
        return 0

    def current(self) -> tuple[int, int] | None:
        return self.order[-1] if self.order else None

    def cycles_total(self) -> int | None:
        """The measurement cycles of the run (this attempt's plan), if its size is known."""
        steps, ul = self.info.get("steps"), self.info.get("ul_per_step")
        vol = (self.info.get("params") or {}).get("volume_ul")
        if not steps or not ul or not vol:
            return None
        per = 2 * max(int(round(vol / ul)), 1)
        return int(round(steps / per)) + (self._first_measured or 0)

    def eta_s(self) -> float | None:
        """Rig seconds left in the measurement (its steps at the recent step period)."""
        steps = self.info.get("steps")
        if not steps or self._step_dt.n == 0:
            return None
        left = max(steps - self.measured_steps, 0)
        return float(left * np.median(self._step_dt.view()[-64:]))

    def status(self) -> str:
        """One line: protocol, where the run is, the stroke, the flow rate, the ETA."""
        parts = [str(self.info.get("title") or self.protocol or "run")]
        if self.info.get("actuator"):
            parts.append(f"actuator {self.info['actuator']}")
        if self.state not in ("running", "waiting"):
            parts.append(self.state)
        if self.stage == "loading":
            parts.append(f"loading cycle {self.loaded:,}"
                         + (f" of {self.planned_cycles:,}" if self.planned_cycles else ""))
        elif self.stage == "performance" and self.steps:
            n = (self.info.get("params") or {}).get("levels_kpa") or []
            parts.append(f"step {self.steps[-1][1] + 1} of {len(n)} at "
                         f"{self.steps[-1][2]:.1f} kPa")
        elif self.cycle is not None and self.stage in ("measurement", "preconditioning"):
            total = self.cycles_total() if self.stage == "measurement" else None
            parts.append(f"{self.stage} cycle {self.cycle + 1}"
                         + (f" of {total}" if total else ""))
        elif self.stage:
            parts.append(self.stage)
        if self.stroke_volume is not None and self.stage in ("measurement", "preconditioning"):
            parts.append(f"stroke {self.stroke + 1} "
                         f"({'inflating' if self.stroke_volume > 0 else 'deflating'} "
                         f"{abs(self.stroke_volume):.0f} µL)")
            if self.rate_ul_s:
                parts.append(f"{self.rate_ul_s:g} µL/s")
        eta = self.eta_s() if self.state == "running" else None
        if eta is not None and self.stage == "measurement":
            parts.append(f"ETA {_duration(eta)}")
        parts.append(f"t = {_duration(self.t_now)}")
        if self.message:
            parts.append(self.message)
        return " · ".join(parts)


def _segment_label(ev: dict) -> str:
    if "loading_cycles" in ev:
        return f"N = {int(ev['loading_cycles']):,}"
    if "f_y_n" in ev:
        return f"F = {float(ev['f_y_n']):.2f} N ({float(ev.get('mass_g', 0)):g} g)"
    if "rate_ul_s" in ev:
        return f"{float(ev['rate_ul_s']):g} µL/s"
    return f"segment {ev.get('segment', 0)}"


def _int_label(label: str) -> int | None:
    if not label.startswith("N = "):
        return None
    return int(label[4:].replace(",", ""))


def _duration(s: float) -> str:
    s = max(float(s), 0.0)
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.1f} h"
