"""The closed loop's design side: manufacturing scatter, the yield of a placement, and the
placement that maximises it (#10).

A *placement* is one geometry (theta_s, t_s/r_o) per note, all in one material G and radius
r_o. A *build* of it draws each actuator's manufacturing errors (:class:`Tolerances`), reads
its true thresholds off the selection chart at the geometry it really has, scaled by the G it
really has, and asks whether the performance chain would play the melody with them:

1. the measured thresholds (true ones plus the characterisation's noise) in measured order
   must have a signal (#2's solver), and every level must fit between them with its margins
   inside the valve's range (:func:`..performance.place_levels`), else the performance is
   refused;
2. that signal, run through the hysteron simulator at the *true* thresholds from a vented
   line, must sound the preparation's notes and then the melody, note for note.

The *yield* of a placement is the share of builds that play, with a Wilson 95 % interval. Two
placements compared on the same draws (common random numbers) differ only by their design.

The chart carries thresholds, not the full 3D shell; so a build is as true as the chart is
(docs/closed-loop.md says what that leaves out). Units: kPa, mm, degrees.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from scipy.special import log_ndtr

from .demonstrator import Actuator, DemonstratorError, allowed, design_actuators
from .performance import Measured, Refused, place_levels
from .sequence.hysteron import simulate
from .sequence.signal import make_signal
from .sequence.solver import DesignError

RI_OVER_RO = 0.2  # the inner radius of every actuator of the paper (2 mm of 10)
# The least separation of two measured thresholds of one kind that the performance can place a
# level between (kPa): twice the valve's precision. S8's 1.8 kPa gap is a design rule that also
# absorbs the material's scatter, which is known once the actuators are measured. The simulated
# valve is exact; 0.5 kPa is an assumed budget (a real rig's is measured: run piano --gap)
PLAY_GAP_KPA = 0.5
# A threshold's error after the demo's PV characterisation on the simulated rig (kPa; the
# largest seen in tests/test_closedloop.py is below it)
MEAS_SIGMA_KPA = 0.05
# builds below which the Monte Carlo stays in this process: a pool's start costs more than its
# workers save (benchmarks/bench_yield.py)
IN_PROCESS_BELOW = 2_000


@dataclass(frozen=True)
class Tolerances:
    """Manufacturing scatter of one casting (S2).

    ``g_sigma``: relative standard deviation of the shear modulus G of each casting (PDMS
    mixing ratio and curing, S2.2: normal); ``machining_mm``: the mould's machining accuracy
    (S2.1, S4.2: 10 µm), a uniform error of the cone's thickness and of each end of its
    generators (so the angle errs by up to 2 x accuracy / generator length);
    ``alignment_mm``: the largest lateral offset of the mould halves (2H7 pins and holes,
    S4.2: 10 µm), uniform in magnitude. An offset e thins the cone on one side by e sin
    theta_s; the axisymmetric chart cannot hold a wall that varies around, so its effect is
    taken as the thinnest generator's (conservative). ``meas_sigma_kpa``: the PV
    characterisation's error of a threshold (the simulated rig's: ``tests/test_closedloop.py``
    measures it).
    """

    g_sigma: float = 0.05
    machining_mm: float = 0.010
    alignment_mm: float = 0.010
    meas_sigma_kpa: float = MEAS_SIGMA_KPA

    @classmethod
    def none(cls) -> "Tolerances":
        return cls(0.0, 0.0, 0.0, 0.0)

    def reach(self, ro_mm: float) -> tuple[float, float]:
        """The largest geometric error (degrees, t_s/r_o) a build can have."""
        gen = ro_mm * (1 - RI_OVER_RO)  # the shortest generator (theta_s -> 0), mm
        return (math.degrees(2 * self.machining_mm / gen),
                (self.machining_mm + self.alignment_mm) / ro_mm)


@dataclass(frozen=True)
class Draws:
    """Standardised manufacturing errors of ``n`` builds of ``k`` actuators: ``g``, standard
    normal; ``ts``, ``end_a``, ``end_b`` uniform on [-1, 1]; ``align`` uniform on [0, 1];
    ``meas_max``, ``meas_min`` standard normal. Scaled by a :class:`Tolerances` in
    :func:`build`, so two placements can be built from the same draws."""

    g: np.ndarray
    ts: np.ndarray
    end_a: np.ndarray
    end_b: np.ndarray
    align: np.ndarray
    meas_max: np.ndarray
    meas_min: np.ndarray

    @classmethod
    def sample(cls, n: int, k: int, seed: int | None = 0) -> "Draws":
        rng = np.random.default_rng(seed)
        u = lambda: rng.uniform(-1.0, 1.0, (n, k))  # noqa: E731
        return cls(rng.standard_normal((n, k)), u(), u(), u(), rng.uniform(0.0, 1.0, (n, k)),
                   rng.standard_normal((n, k)), rng.standard_normal((n, k)))


@dataclass(frozen=True)
class Built:
    """Builds of one placement: (n, k) arrays of the real geometry, G (kPa) and thresholds
    (kPa, NaN where the real geometry falls outside the chart's region), and the thresholds
    the characterisation measures."""

    theta_deg: np.ndarray
    ts_over_ro: np.ndarray
    g_kpa: np.ndarray
    p_max: np.ndarray
    p_min: np.ndarray
    p_max_measured: np.ndarray
    p_min_measured: np.ndarray


def build(chart, acts: list[Actuator], g_kpa: float, ro_mm: float, tol: Tolerances,
          d: Draws) -> Built:
    """The real actuators of the builds ``d`` draws (a row each) of ``acts`` (a column each, in
    the order of ``acts``)."""
    th0 = np.array([a.theta_deg for a in acts])[None, :]
    ts0 = np.array([a.ts_over_ro for a in acts])[None, :] * ro_mm
    gen = ro_mm * (1 - RI_OVER_RO) / np.cos(np.radians(th0))  # generator length, mm
    th = th0 + np.degrees(tol.machining_mm * (d.end_a - d.end_b) / gen)
    ts = (ts0 + tol.machining_mm * d.ts
          - tol.alignment_mm * d.align * np.sin(np.radians(th0))) / ro_mm
    g = g_kpa * (1.0 + tol.g_sigma * d.g)
    pmax = g * chart.value("p_max", th, ts)
    pmin = g * chart.value("p_min", th, ts)
    return Built(th, ts, g, pmax, pmin, pmax + tol.meas_sigma_kpa * d.meas_max,
                 pmin + tol.meas_sigma_kpa * d.meas_min)


# --- one build's verdict ---------------------------------------------------------------------

_SIGNALS: dict = {}  # (notes, s_max, s_min) -> Signal or None; per process


def _signal(notes: tuple, s_max: tuple, s_min: tuple):
    key = (notes, s_max, s_min)
    if key not in _SIGNALS:
        try:
            _SIGNALS[key] = make_signal(list(notes), list(s_max), list(s_min))
        except DesignError:
            _SIGNALS[key] = None
    return _SIGNALS[key]


def verdict(notes, names, p_max, p_min, p_max_meas, p_min_meas, *, meas_sigma_kpa: float,
            gap_kpa: float = PLAY_GAP_KPA, low_kpa: float = 0.0, high_kpa: float = 60.0) -> str:
    """``"ok"`` when the chain plays ``notes`` on these actuators, else why not: ``"chart"``
    (a real geometry outside the chart), ``"order"`` (the measured orderings play no signal),
    ``"levels"`` (refused: thresholds too close, or a level outside the valve's range),
    ``"played"`` (the signal sounds other notes at the true thresholds)."""
    if not (np.all(np.isfinite(p_max)) and np.all(np.isfinite(p_min))) or np.any(
            p_max <= p_min):
        return "chart"
    used = list(dict.fromkeys(notes))
    col = {n: i for i, n in enumerate(names)}
    meas = {n: Measured(float(p_max_meas[col[n]]), float(p_min_meas[col[n]]),
                        meas_sigma_kpa, meas_sigma_kpa) for n in used}
    s_max = tuple(sorted(used, key=lambda n: meas[n].p_max))
    s_min = tuple(sorted(used, key=lambda n: meas[n].p_min))
    sig = _signal(tuple(notes), s_max, s_min)
    if sig is None:
        return "order"
    steps = list(sig.preparation) + list(sig.performance)
    try:
        levels = place_levels(steps, meas, gap_kpa=gap_kpa, low_kpa=low_kpa, high_kpa=high_kpa)
    except Refused:
        return "levels"
    idx = [col[n] for n in used]
    sim = simulate(p_max[idx], p_min[idx], [0.0, *levels], names=used)
    return "ok" if sim.notes == [*sig.preparation_notes, *notes] else "played"


def verdicts(notes, names, b: Built, *, meas_sigma_kpa: float, gap_kpa: float = PLAY_GAP_KPA,
             low_kpa: float = 0.0, high_kpa: float = 60.0) -> list[str]:
    """:func:`verdict` of every build in ``b`` (a row each)."""
    return [verdict(notes, names, b.p_max[i], b.p_min[i], b.p_max_measured[i],
                    b.p_min_measured[i], meas_sigma_kpa=meas_sigma_kpa, gap_kpa=gap_kpa,
                    low_kpa=low_kpa, high_kpa=high_kpa) for i in range(b.p_max.shape[0])]


def _chunk(args) -> list[str]:
    notes, names, arrays, kw = args
    return verdicts(notes, names, Built(*arrays), **kw)


@contextmanager
def executor(builds: int, workers: int = 2, scheduler: str | None = None):
    """Where :func:`yield_of` computes: a dask.distributed client when ``scheduler`` is given,
    the parameter study's process pool (:func:`.shell.study.shell_pool`) for ``workers`` > 1
    and at least :data:`IN_PROCESS_BELOW` builds, else None (this process)."""
    if scheduler:
        try:
            from dask.distributed import Client
        except ImportError:
            raise DemonstratorError("--scheduler needs dask.distributed: pip install "
                                    "'dask[distributed]'") from None
        client = Client(scheduler)
        try:
            yield client
        finally:
            client.close()
    elif workers > 1 and builds >= IN_PROCESS_BELOW:
        from .shell.study import shell_pool

        with shell_pool(workers) as pool:
            yield pool
    else:
        yield None


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float, float]:
    """(k/n, lower, upper): the Wilson score interval (95 % by default)."""
    if n == 0:
        return (float("nan"),) * 3
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    # at k = 0 and k = n one end is exactly 0 or 1; rounding would leave it a hair off
    return p, 0.0 if k == 0 else mid - half, 1.0 if k == n else mid + half


@dataclass
class YieldResult:
    """The verdict of every build, the yield with its interval, why builds failed, and which
    neighbouring thresholds (in the designed orders) came closer than the gap in them."""

    verdicts: list[str]
    yield_: tuple[float, float, float]
    reasons: dict
    pairs: dict

    def as_dict(self) -> dict:
        return {"yield": list(self.yield_), "builds": len(self.verdicts),
                "played": self.verdicts.count("ok"), "reasons": self.reasons,
                "failing_pairs": self.pairs}


def close_pairs(names, b: Built, s_max, s_min, gap_kpa: float, rows=None, *,
                high_kpa: float = 60.0) -> dict:
    """How often each pair of neighbours in the designed orders ended closer than
    ``gap_kpa`` (or the wrong way round), over ``rows`` (default all builds); most first. The
    supply's ends count as neighbours: ``"p_min 0kPa<X"`` where the lowest p_min came within
    half a gap of 0 kPa, ``"p_max X<60kPa"`` where the highest p_max came within half a gap
    of the supply's ``high_kpa``. Measured thresholds, as the performance sees them."""
    col = {n: i for i, n in enumerate(names)}
    rows = np.arange(b.p_max.shape[0]) if rows is None else np.asarray(rows, int)
    out = {}
    for kind, order, arr in (("p_max", s_max, b.p_max_measured),
                             ("p_min", s_min, b.p_min_measured)):
        for lo, hi in zip(order, order[1:]):
            gap = arr[rows, col[hi]] - arr[rows, col[lo]]
            out[f"{kind} {lo}<{hi}"] = int(np.count_nonzero(~(gap >= gap_kpa)))
    out[f"p_min 0kPa<{s_min[0]}"] = int(np.count_nonzero(
        ~(b.p_min_measured[rows, col[s_min[0]]] >= gap_kpa / 2)))
    out[f"p_max {s_max[-1]}<{high_kpa:g}kPa"] = int(np.count_nonzero(
        ~(b.p_max_measured[rows, col[s_max[-1]]] <= high_kpa - gap_kpa / 2)))
    return dict(sorted(((k, v) for k, v in out.items() if v), key=lambda kv: -kv[1]))


def yield_of(notes, acts: list[Actuator], b: Built, s_max, s_min, *, tol: Tolerances,
             gap_kpa: float = PLAY_GAP_KPA, high_kpa: float = 60.0, executor=None,
             chunk: int | None = None, progress=None) -> YieldResult:
    """The yield of the builds ``b`` of ``acts``, their verdicts computed on ``executor``
    (anything with ``submit``: a process pool or a dask client) in chunks of ``chunk``
    builds (default: 40 chunks, at least 50 builds each), or here when None. ``progress(k)``
    is called with each chunk's size."""
    names = [a.name for a in acts]
    kw = dict(meas_sigma_kpa=tol.meas_sigma_kpa, gap_kpa=gap_kpa, high_kpa=high_kpa)
    n = b.p_max.shape[0]
    chunk = chunk or max(50, n // 40)
    fields = list(Built.__dataclass_fields__)
    jobs = [(tuple(notes), names, [getattr(b, f)[i : i + chunk] for f in fields], kw)
            for i in range(0, n, chunk)]
    futs = None if executor is None else [executor.submit(_chunk, j) for j in jobs]
    out: list[str] = []
    for k, j in enumerate(jobs):
        out += _chunk(j) if futs is None else futs[k].result()
        if progress:
            progress(len(j[2][0]))
    reasons = {r: out.count(r) for r in ("order", "levels", "played", "chart") if r in out}
    failed = [i for i, v in enumerate(out) if v != "ok"]
    pairs = close_pairs(names, b, s_max, s_min, gap_kpa, failed, high_kpa=high_kpa)
    return YieldResult(out, wilson(out.count("ok"), n), reasons, pairs)


# --- placements --------------------------------------------------------------------------

RELAX = (1.0, 1.25, 1.5, 2.0, 3.0)  # the sensitivity limits' factors rules_placement tries


def rules_placement(chart, s_max, s_min, g_kpa: float, *, gap_kpa: float = 1.8,
                    supply_kpa: float = 60.0, inset=(0.0, 0.0),
                    play_gap_kpa: float = PLAY_GAP_KPA) -> tuple[list[Actuator], float, float]:
    """The paper's rules (S8): the 1.8 kPa gap (with the 10 % margin of S4.4), the stroke, and
    the sensitivity limits dp_max/dtheta_s <= 0.002 G per degree and dp_max/dt_s <= 1.0 G/r_o.

    The rules say nothing of the supply's floor, but the valve cannot make a vacuum: without
    one they place Ode to Joy's D4 at p_min 0.004 kPa, which nothing resets. So the lowest
    p_min keeps the largest of these floors that admits a placement: the gap (0 kPa as one
    more threshold), half of it, the performance's ``play_gap_kpa``, half of that. Where no
    floor admits one, both sensitivity limits are relaxed together by the first factor of
    :data:`RELAX` that does. Returns (actuators, the factor, the floor in kPa). ``inset``: as
    for :func:`..demonstrator.allowed` (the closed loop passes :meth:`Tolerances.reach`)."""
    last = None
    for k in RELAX:
        for floor in (gap_kpa, gap_kpa / 2, play_gap_kpa, play_gap_kpa / 2):
            try:
                return design_actuators(chart, s_max, s_min, g_kpa, supply_kpa=supply_kpa,
                                        gap_kpa=gap_kpa, p_min_floor_kpa=floor,
                                        dtheta_max=0.002 * k, dts_max=1.0 * k,
                                        inset=inset), k, floor
            except DemonstratorError as e:
                last = e
    raise DemonstratorError(f"{last} (with the sensitivity limits relaxed up to "
                            f"{RELAX[-1]:g}x)")


def spread(chart, theta, ts, g_kpa, ro_mm, tol: Tolerances, name: str,
           own_sd=None) -> np.ndarray:
    """Standard deviation (kPa) of a threshold at each candidate under ``tol``: G's relative
    scatter, the chart's slopes times the geometric errors' standard deviations, and the
    chart's own (p/G: ``own_sd``, else ``chart.sd``; a calibrated chart's uncertainty, 0 for
    the model's)."""
    h_th, h_ts = (max(x, 1e-4) for x in tol.reach(ro_mm))  # inside the chart (allowed inset)
    v = chart.value(name, theta, ts)
    d_th = (chart.value(name, theta + h_th, ts) - chart.value(name, theta - h_th, ts)) / (2 * h_th)
    d_ts = (chart.value(name, theta, ts + h_ts) - chart.value(name, theta, ts - h_ts)) / (2 * h_ts)
    gen = ro_mm * (1 - RI_OVER_RO) / np.cos(np.radians(theta))
    s_th = np.degrees(tol.machining_mm * math.sqrt(2 / 3) / gen)  # (a - b), a, b ~ U(-1, 1)
    s_ts = np.sqrt(tol.machining_mm ** 2 / 3
                     + (tol.alignment_mm * np.sin(np.radians(theta))) ** 2 / 12) / ro_mm
    geo = np.nan_to_num(np.hypot(d_th * s_th, d_ts * s_ts), nan=1e3)
    own = np.nan_to_num(chart.sd(name, theta, ts) if own_sd is None else own_sd, nan=0.0)
    return g_kpa * np.sqrt((tol.g_sigma * v) ** 2 + geo ** 2 + own ** 2)


def _log_apart(lo, hi, s_lo, s_hi, gap_kpa: float):
    """log P(hi - lo >= gap_kpa) for independent normal thresholds with means lo, hi and
    standard deviations s_lo, s_hi (kPa; a fixed bound has s = 0)."""
    return log_ndtr((hi - lo - gap_kpa) / np.hypot(s_lo, s_hi))


def _end_margin(gap_kpa: float, tol: Tolerances) -> float:
    """How far (kPa) the lowest p_min must stay above 0 and the highest p_max below the supply
    in the yield's smooth estimate."""
    return gap_kpa / 2 + 3 * tol.meas_sigma_kpa


def robust_placement(chart, s_max, s_min, g_kpa: float, ro_mm: float, tol: Tolerances, *,
                     gap_kpa: float = PLAY_GAP_KPA, supply_kpa: float = 60.0, start=None,
                     n: int = 121, sweeps: int = 30) -> list[Actuator]:
    """The placement (one chart geometry per note, in ``s_max`` order) that maximises the
    yield's smooth estimate under ``tol``: the product over neighbouring thresholds in each
    designed order of P(they end at least ``gap_kpa`` apart the right way: the performance's
    separation, not S8's design gap, since the placement's own scatter is what it weighs), and of P(the
    lowest p_min stays one margin above 0 kPa and the highest p_max one below the supply),
    each a normal probability from the thresholds' scatter (:func:`spread`). The stroke and
    the supply stay hard limits; the sensitivity limits are replaced by the tolerances
    themselves. Coordinate ascent over the chart's raster from ``start`` (default the rules'
    placement, or where none exists the 1.8 kPa gap's alone), one actuator at a time, until no move improves the estimate. The Monte Carlo
    of :func:`yield_of` then judges the result."""
    inset = tol.reach(ro_mm)
    cand = allowed(chart, g_kpa, dtheta_max=np.inf, dts_max=np.inf, supply_kpa=supply_kpa, n=n,
                   inset=inset)
    if cand["p_max"].size == 0:
        raise DemonstratorError("no geometry of the chart satisfies the stroke and supply "
                                "constraints")
    P, Q = cand["p_max"], cand["p_min"]
    SP = spread(chart, cand["theta"], cand["ts"], g_kpa, ro_mm, tol, "p_max")
    SQ = spread(chart, cand["theta"], cand["ts"], g_kpa, ro_mm, tol, "p_min")
    floor_m = _end_margin(gap_kpa, tol)
    if start is None:
        try:
            start = rules_placement(chart, s_max, s_min, g_kpa, supply_kpa=supply_kpa,
                                    inset=inset, play_gap_kpa=gap_kpa)[0]
        except DemonstratorError:  # beyond the rules: the 1.8 kPa gap alone, then ascend
            start = design_actuators(chart, s_max, s_min, g_kpa, supply_kpa=supply_kpa,
                                     dtheta_max=np.inf, dts_max=np.inf, margin=0.0,
                                     p_min_floor_kpa=gap_kpa / 2, inset=inset)
    th, ts = np.asarray(cand["theta"]), np.asarray(cand["ts"])
    pos = [int(np.argmin((th - a.theta_deg) ** 2 + (100 * (ts - a.ts_over_ro)) ** 2))
           for a in start]
    names = list(s_max)
    rmax = {x: i for i, x in enumerate(s_max)}
    rmin = {x: i for i, x in enumerate(s_min)}

    def terms(i: int, c):
        """The log-probabilities that involve note ``names[i]`` placed at candidates c."""
        x = names[i]
        tot = np.zeros(np.size(c))
        for order, r, V, S in ((s_max, rmax, P, SP), (s_min, rmin, Q, SQ)):
            k = r[x]
            if k > 0:
                j = pos[names.index(order[k - 1])]
                tot += _log_apart(V[j], V[c], S[j], S[c], gap_kpa)
            if k + 1 < len(order):
                j = pos[names.index(order[k + 1])]
                tot += _log_apart(V[c], V[j], S[c], S[j], gap_kpa)
        if rmin[x] == 0:
            tot += _log_apart(floor_m, Q[c], 0.0, SQ[c], 0.0)
        if rmax[x] == len(s_max) - 1:
            tot += _log_apart(P[c], supply_kpa - floor_m, SP[c], 0.0, 0.0)
        return tot

    everything = np.arange(P.size)
    for _ in range(sweeps):
        moved = False
        for i in range(len(names)):
            t = terms(i, everything)
            best = int(np.argmax(t))
            if t[best] > terms(i, np.array([pos[i]]))[0] + 1e-12:
                pos[i], moved = best, True
        if not moved:
            break
    return [Actuator(x, float(P[c]), float(Q[c]), float(th[c]), float(ts[c]))
            for x, c in zip(names, pos)]


class YieldEstimate:
    """The smooth estimate :func:`robust_placement` maximises, for one placement: ``est()``
    with the chart's own standard deviations, ``est(own_sd)`` with others in their place
    ({"p_max": ..., "p_min": ...}, p/G, at the actuators in ``s_max`` order: what a
    measurement would leave). Everything but the chart's own scatter is computed once."""

    def __init__(self, chart, acts, s_max, s_min, g_kpa, ro_mm, tol, *, gap_kpa=PLAY_GAP_KPA,
                 supply_kpa=60.0):
        by = {a.name: a for a in acts}
        th = np.array([by[x].theta_deg for x in s_max])
        ts = np.array([by[x].ts_over_ro for x in s_max])
        self.V = {"p_max": g_kpa * chart.value("p_max", th, ts),
                  "p_min": g_kpa * chart.value("p_min", th, ts)}
        zero = np.zeros(th.size)
        self.base = {q: spread(chart, th, ts, g_kpa, ro_mm, tol, q, zero) for q in self.V}
        self.own = {q: np.nan_to_num(chart.sd(q, th, ts), nan=0.0) for q in self.V}
        self.g, self.gap, self.supply = g_kpa, gap_kpa, supply_kpa
        self.margin = _end_margin(gap_kpa, tol)
        self.s_max, self.s_min = list(s_max), list(s_min)

    def __call__(self, own_sd=None) -> float:
        own = {**self.own, **(own_sd or {})}
        S = {q: np.hypot(self.base[q], self.g * np.asarray(own[q])) for q in self.V}
        i = {x: k for k, x in enumerate(self.s_max)}
        P, Q = self.V["p_max"], self.V["p_min"]
        tot = 0.0
        for order, V, s in ((self.s_max, P, S["p_max"]), (self.s_min, Q, S["p_min"])):
            for a, b in zip(order, order[1:]):
                tot += float(_log_apart(V[i[a]], V[i[b]], s[i[a]], s[i[b]], self.gap))
        lo, hi = i[self.s_min[0]], i[self.s_max[-1]]
        tot += float(_log_apart(self.margin, Q[lo], 0.0, S["p_min"][lo], 0.0))
        tot += float(_log_apart(P[hi], self.supply - self.margin, S["p_max"][hi], 0.0, 0.0))
        return tot


def log_yield_estimate(chart, acts, s_max, s_min, g_kpa, ro_mm, tol, *, gap_kpa=PLAY_GAP_KPA,
                       supply_kpa=60.0) -> float:
    """The smooth estimate :func:`robust_placement` maximises, for any placement."""
    return YieldEstimate(chart, acts, s_max, s_min, g_kpa, ro_mm, tol, gap_kpa=gap_kpa,
                         supply_kpa=supply_kpa)()
