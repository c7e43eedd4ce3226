"""Physics of the simulated rig: actuator PV curves, the water circuit, the supply line, keys.

Units: pressure kPa, volume µL, time s, displacement mm, force N.

An actuator's quasi-static behaviour is an equilibrium path in the (V, p) plane that may fold
back in V (an S-curve). Under volume control the stable branches are the stretches where V
increases along the path; at the end of one the shell jumps at constant volume to the next
(an isochoric snap, ▶), and below the start of a branch it jumps back (◀). Under pressure
control it behaves as a hysteron with p_max (maximum of the first branch) and p_min (minimum of
the last). :class:`PVCurve` holds the path; :func:`synthetic_curve` builds one from thresholds
and volumes; any tabulated path (for example from the shell model) works the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

P_ATM_KPA = 101.325


class PhysicsError(InputError):
    pass


@dataclass
class PVCurve:
    """An equilibrium path (V, p, y) with its volume-controlled branches.

    ``v_ul``, ``p_kpa``, ``y_mm``: the path in order of increasing deformation; V may fold back.
    """

    v_ul: np.ndarray
    p_kpa: np.ndarray
    y_mm: np.ndarray
    branches: list[tuple[int, int]] = field(init=False)

    def __post_init__(self) -> None:
        self.v_ul = np.asarray(self.v_ul, float)
        self.p_kpa = np.asarray(self.p_kpa, float)
        self.y_mm = np.asarray(self.y_mm, float)
        n = self.v_ul.size
        if n < 3 or self.p_kpa.size != n or self.y_mm.size != n:
            raise PhysicsError("a PV curve needs at least 3 points of V, p and y of equal length")
        if not (np.all(np.isfinite(self.v_ul)) and np.all(np.isfinite(self.p_kpa))):
            raise PhysicsError("the PV curve contains NaN or infinite values")
        dv = np.diff(self.v_ul)
        rising = dv > 0
        self.branches = []
        i = 0
        while i < n - 1:
            j = i
            while j < n - 1 and rising[j] == rising[i]:
                j += 1
            if rising[i]:
                self.branches.append((i, j))
            i = j
        if not self.branches:
            raise PhysicsError("the PV curve never increases in volume")
        for k in range(len(self.branches) - 1):
            if not self.v_start(k + 1) < self.v_end(k):
                raise PhysicsError(f"branches {k} and {k + 1} do not overlap in volume")
        if len(self.branches) > 2:
            ups = [self.v_end(k) for k in range(len(self.branches) - 1)]
            downs = [self.v_start(k + 1) for k in range(len(self.branches) - 1)]
            if np.any(np.diff(ups) <= 0) or np.any(np.diff(downs) <= 0):
                raise PhysicsError("snap volumes must increase from one fold to the next")

    def v_start(self, k: int) -> float:
        return float(self.v_ul[self.branches[k][0]])

    def v_end(self, k: int) -> float:
        return float(self.v_ul[self.branches[k][1]])

    @property
    def n_branches(self) -> int:
        return len(self.branches)

    def snap_volumes(self) -> list[tuple[float, float]]:
        """(▶ inflation, ◀ deflation) isochoric threshold volumes of each fold."""
        return [(self.v_end(k), self.v_start(k + 1)) for k in range(self.n_branches - 1)]

    def branch_arrays(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        a, b = self.branches[k]
        return self.v_ul[a : b + 1], self.p_kpa[a : b + 1], self.y_mm[a : b + 1]

    def _slopes(self) -> list[np.ndarray]:
        cached = getattr(self, "_slope_cache", None)
        if cached is None:
            cached = []
            for k in range(self.n_branches):
                bv, _, by = self.branch_arrays(k)
                cached.append(np.gradient(by, bv) if bv.size > 1 else np.zeros(1))
            self._slope_cache = cached
        return cached

    @property
    def p_max(self) -> float:
        """Isobaric threshold on inflation: first local maximum of p (first branch)."""
        _, p, _ = self.branch_arrays(0)
        return float(p.max())

    @property
    def p_min(self) -> float:
        """Isobaric threshold on deflation: minimum of p on the last branch."""
        _, p, _ = self.branch_arrays(self.n_branches - 1)
        return float(p.min())

    def branch_state(self, v: np.ndarray, start: int) -> np.ndarray:
        """Branch index at each volume of a volume history, from branch ``start``.

        Each fold is a relay on V (on above its ▶ volume, off below its ◀ volume), so the
        whole history is vectorised with a forward fill per fold.
        """
        v = np.asarray(v, float)
        state = np.zeros(v.size, dtype=np.int64)
        for k, (up, down) in enumerate(self.snap_volumes()):
            on = v > up
            off = v < down
            decisive = on | off
            idx = np.where(decisive, np.arange(v.size), -1)
            np.maximum.accumulate(idx, out=idx)
            init = start > k
            rel = np.where(idx >= 0, on[np.maximum(idx, 0)], init)
            state += rel
        return state

    def evaluate(self, v: np.ndarray, branch: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p, y, dy/dV) on the given branches at volumes v (extrapolated flat at the ends)."""
        p = np.empty(v.size)
        y = np.empty(v.size)
        dy = np.empty(v.size)
        slopes = self._slopes()
        first = int(branch[0]) if branch.size else 0
        uniform = branch.size and bool(np.all(branch == first))
        for k in ([first] if uniform else range(self.n_branches)):
            m = slice(None) if uniform else branch == k
            bv, bp, by = self.branch_arrays(k)
            vk = v[m]
            p[m] = _interp_linear_ends(vk, bv, bp)
            y[m] = _interp_linear_ends(vk, bv, by)
            dy[m] = np.interp(vk, bv, slopes[k])
        return p, y, dy

    def v_at_pressure(self, p: float, branch: int) -> float:
        """Volume on a branch where the pressure first reaches ``p`` (monotone part)."""
        bv, bp, _ = self.branch_arrays(branch)
        if branch == 0:
            k = int(np.argmax(bp))
            return float(np.interp(p, bp[: k + 1], bv[: k + 1]))
        k = int(np.argmin(bp))
        return float(np.interp(p, bp[k:], bv[k:]))


def _interp_linear_ends(x: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """``np.interp``, continued along the end slopes instead of flat: an actuator short of
    water (a leak) is sucked in, its pressure goes below zero along its initial stiffness."""
    out = np.interp(x, xp, fp)
    if xp.size >= 2:
        lo, hi = x < xp[0], x > xp[-1]
        if lo.any():
            out[lo] = fp[0] + (x[lo] - xp[0]) * (fp[1] - fp[0]) / (xp[1] - xp[0])
        if hi.any():
            out[hi] = fp[-1] + (x[hi] - xp[-1]) * (fp[-1] - fp[-2]) / (xp[-1] - xp[-2])
    return out


def synthetic_curve(
    p_max: float,
    p_min: float,
    *,
    v_pmax: float = 350.0,
    v_up: float = 520.0,
    v_pmin: float = 470.0,
    v_down: float = 300.0,
    v_end: float = 1200.0,
    stroke_mm: float = 6.0,
    folds: int = 1,
    points: int = 400,
    slope_up: float | None = None,
    slope0: float | None = None,
) -> PVCurve:
    """A smooth S-shaped PV curve with the given thresholds and volumes.

    Isobaric thresholds p_max (at volume v_pmax on the retracted branch) and p_min (at v_pmin on
    the extended branch); isochoric snaps at v_up (▶) and v_down (◀). ``folds`` > 1 adds
    intermediate branches (a curve with several snaps, Fig. 3A sample 4). The apex rises by
    ``stroke_mm`` between the retracted and extended branch. ``slope_up`` (kPa/µL): how fast
    the everted shell stiffens past the inflation snap (default: as the 10 mm actuator of Fig.
    2A, back at p_max some 180 µL later). ``slope0`` (kPa/µL): the curve's slope at V = 0,
    as a shell's stress-free stiffness gives it (G/r_o^3 times the chart's ``slope0``); the
    retracted branch up to p_max is then 1 - (1 - V/v_pmax)^c with c = slope0 v_pmax / p_max
    (at least 1.05), so that a casting's G can be fitted on it as on a real curve; default
    the older shape, p_max s e^(1 - s), whose initial slope is e p_max / v_pmax.
    """
    if not p_max > 0:
        raise PhysicsError(f"p_max ({p_max:g} kPa) must be positive: the actuator snaps on "
                           "inflation")
    if not p_max > p_min:
        raise PhysicsError(f"p_max ({p_max} kPa) must be greater than p_min ({p_min} kPa)")
    if not (np.isfinite(p_max) and np.isfinite(p_min) and p_max < 1e4):
        raise PhysicsError(f"p_max {p_max:g} and p_min {p_min:g} kPa must be finite pressures "
                           "below 10 MPa")
    if not 0 < v_down < v_pmin < v_up < v_end or not 0 < v_pmax < v_up:
        raise PhysicsError(
            "volumes must satisfy 0 < v_down < v_pmin < v_up < v_end and v_pmax < v_up "
            f"(got v_down={v_down}, v_pmin={v_pmin}, v_up={v_up}, v_pmax={v_pmax}, v_end={v_end})"
        )
    if folds < 1:
        raise PhysicsError("folds must be >= 1")

    rise = None if slope0 is None else max(1.05, float(slope0) * v_pmax / p_max)

    def retracted(v):
        s = v / v_pmax
        if rise is None:
            return p_max * s * np.exp(1 - s)
        return p_max * np.where(s <= 1, 1 - np.abs(1 - s) ** rise, s * np.exp(1 - s))

    p_up = retracted(v_up)
    p_dn_target = p_min + 0.5 * (retracted(v_down) - p_min)
    p_after_up = p_min + 0.45 * (p_up - p_min)
    k_hi = (p_after_up - p_min) / (v_up - v_pmin) ** 2
    # beyond the inflation snap the everted shell stiffens slowly (Fig. 2A): it is back at
    # p_max some 180 µL later, which is the isobaric end point of the snap
    if slope_up is None:
        slope_up = 0.03 * p_max / 13.29

    def extended(v):
        lo = p_min + (p_dn_target - p_min) * ((v_pmin - v) / (v_pmin - v_down)) ** 2
        mid = p_min + k_hi * (v - v_pmin) ** 2
        hi = p_after_up + slope_up * (v - v_up)
        return np.where(v < v_pmin, lo, np.where(v < v_up, mid, hi))

    du = 0.15 * (v_end - v_up) / folds
    dd = 0.5 * (v_pmin - v_down) / folds
    shift = (folds - 1) * du  # the extended branch moves right past the intermediate folds
    ups = [v_up + f * du for f in range(folds)]
    downs = [v_down + f * dd for f in range(folds - 1)] + [v_down + shift]
    spans = [(0.0, ups[0])] + [(downs[k - 1], ups[k]) for k in range(1, folds)]
    spans.append((downs[-1], v_end))
    segs_v, segs_p, segs_y = [], [], []
    for k, (a, b) in enumerate(spans):
        vb = np.linspace(a, b, points)
        if k == folds:
            pb = extended(vb - shift)
        else:
            # intermediate, partly snapped states: each fold drops the pressure by 12 %
            pb = retracted(vb) * (1 - 0.12 * k)
        yb = 0.002 * vb + k / folds * stroke_mm
        if segs_v:  # the unstable stretch between two branches: a straight line
            segs_v.append(np.linspace(segs_v[-1][-1], vb[0], 12)[1:-1])
            segs_p.append(np.linspace(segs_p[-1][-1], pb[0], 12)[1:-1])
            segs_y.append(np.linspace(segs_y[-1][-1], yb[0], 12)[1:-1])
        segs_v.append(vb)
        segs_p.append(pb)
        segs_y.append(yb)
    return PVCurve(np.concatenate(segs_v), np.concatenate(segs_p), np.concatenate(segs_y))


@dataclass
class ActuatorModel:
    """One actuator: its PV curve and the effects around it.

    * Mullins softening: pressures scaled by ``1 + mullins * exp(-cycles / mullins_cycles)``.
    * Rate dependence: ``viscous_kpa_s_per_ul * dV/dt`` added (inflation reads higher).
    * Apex load ``load_n``: eq. 8, ``p += F_y * dy/dV`` (1 N*mm/µL = 1000 kPa).
    * Fatigue drift: pressures scaled by ``1 + drift_per_cycle * cycles``.
    * Viscoelastic shift (S3.4): cyclic loading under pressure lowers the pressures by
      ``visco_kpa`` at p_max (in proportion elsewhere); each loading cycle takes it a fraction
      ``1/visco_cycles`` of the way to ``visco_kpa_max``, and at rest it recovers with time
      constant ``visco_recovery_s``. The paper: 0.5 kPa after 1000 cycles, gone after an hour.
    * Burst above ``burst_kpa``: the actuator leaks everything and reads 0 kPa from then on.
    * Stress relaxation (a standard linear solid in pressure): the pressure is the elastic
      one less ``q``, which follows ``relax`` times the elastic pressure with time constant
      ``relax_tau_s``; at constant volume the pressure decays exponentially by the fraction
      ``relax`` of it, with exactly that time constant. Off by default (``relax`` 0).
    """

    curve: PVCurve
    name: str = "A"
    mullins: float = 0.06
    mullins_cycles: float = 1.5
    viscous_kpa_s_per_ul: float = 0.0003
    load_n: float = 0.0
    drift_per_cycle: float = 0.0
    burst_kpa: float | None = None
    key_threshold_mm: float | None = None
    visco_kpa_max: float = 0.0
    visco_cycles: float = 300.0
    visco_recovery_s: float = 600.0

    branch: int = 0
    cycles: int = 0
    burst: bool = False
    visco_kpa: float = 0.0
    visco_t: float | None = None  # since when the shift recovers (None: under loading)
    relax: float = 0.0
    relax_tau_s: float = 60.0
    relax_q: float = 0.0  # the relaxed part of the pressure (kPa) at relax_t
    relax_t: float | None = None

    def scale(self) -> float:
        return ((1.0 + self.mullins * np.exp(-self.cycles / self.mullins_cycles))
                * (1.0 + self.drift_per_cycle * self.cycles)
                * (1.0 - self.visco_kpa / self.curve.p_max))

    def loaded(self, n: int) -> None:
        """``n`` more loading cycles under pressure: the viscoelastic shift grows."""
        if n > 0 and self.visco_kpa_max:
            self.visco_kpa = self.visco_kpa_max - (self.visco_kpa_max - self.visco_kpa) * float(
                np.exp(-n / self.visco_cycles))
        self.visco_t = None

    def rest_from(self, t: float) -> None:
        """At rest from time ``t`` (s): the viscoelastic shift recovers from then on."""
        if self.visco_t is None:
            self.visco_t = float(t)

    def relax_to(self, t: float) -> None:
        """Let the viscoelastic shift recover up to time ``t`` (s)."""
        if self.visco_t is not None and t > self.visco_t:
            self.visco_kpa *= float(np.exp(-(t - self.visco_t) / self.visco_recovery_s))
            self.visco_t = float(t)

    def relaxed(self, t: np.ndarray, p_el: np.ndarray) -> np.ndarray:
        """The pressure (kPa) at ascending times ``t`` (s) after stress relaxation, from the
        elastic pressure ``p_el`` there; advances the relaxation's state. The exact update
        of dq/dt = (relax p_el - q) / tau over each interval, p_el held."""
        if not self.relax or t.size == 0:
            return p_el
        t = np.asarray(t, float)
        p_el = np.asarray(p_el, float)
        t0 = float(t[0]) if self.relax_t is None else self.relax_t
        a = np.exp(-np.maximum(np.diff(np.concatenate([[t0], t])), 0.0) / self.relax_tau_s)
        u = (1.0 - a) * self.relax * p_el
        q = np.empty(t.size)
        qk = self.relax_q
        if t.size > 2 and np.allclose(a[1:], a[1]):  # a uniform stretch: one linear filter
            from scipy.signal import lfilter

            q[0] = qk = a[0] * qk + u[0]
            q[1:] = lfilter([1.0], [1.0, -a[1]], u[1:], zi=[a[1] * qk])[0]
        else:
            for k in range(t.size):
                qk = a[k] * qk + u[k]
                q[k] = qk
        self.relax_q, self.relax_t = float(q[-1]), float(t[-1])
        return p_el - q

    def replay_relaxation(self, t, p, until_s: float) -> None:
        """The relaxation's state at ``until_s`` after the recorded pressures ``p`` (kPa) at
        times ``t`` (s, a resumed run's record: p is the elastic pressure less q, so q
        follows from it), the volume held from the last record on (the pump stops where it
        is when a run ends)."""
        if not self.relax:
            return
        t, p = np.asarray(t, float), np.asarray(p, float)
        m = np.isfinite(t) & np.isfinite(p)
        t, p = t[m], p[m]
        order = np.argsort(t, kind="stable")
        t, p = t[order], p[order]
        r, tau, q, prev = self.relax, self.relax_tau_s, 0.0, None
        for tk, pk in zip(t, p):
            a = 1.0 if prev is None else float(np.exp(-max(tk - prev, 0.0) / tau))
            q = (a * q + (1.0 - a) * r * pk) / (1.0 - (1.0 - a) * r)
            prev = tk
        if prev is not None and until_s > prev:
            eq = r * (p[-1] + q)
            q = eq + (q - eq) * float(np.exp(-(until_s - prev) / tau))
        self.relax_q, self.relax_t = q, float(until_s)

    def respond_volume(self, v: np.ndarray, dvdt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pressure and apex height along a volume history; updates branch and cycle count."""
        if self.burst:
            return np.zeros(v.size), np.zeros(v.size)
        br = self.curve.branch_state(v, self.branch)
        p, y, dy = self.curve.evaluate(v, br)
        scale = self.scale()
        p = p * scale + self.viscous_kpa_s_per_ul * dvdt + 1000.0 * self.load_n * dy
        # cycles: completed returns to the first branch after reaching the last
        last = self.curve.n_branches - 1
        if last > 0:
            seq = np.concatenate([[self.branch], br])
            self.cycles += int(np.count_nonzero((seq[1:] == 0) & (seq[:-1] != 0)))
        self.branch = int(br[-1]) if br.size else self.branch
        if self.burst_kpa is not None and np.any(p > self.burst_kpa):
            k = int(np.argmax(p > self.burst_kpa))
            self.burst = True
            p[k:] = 0.0
        return p, y

    def condition(self, history_ul: np.ndarray) -> None:
        """Go through a recorded volume history (µL) and end relieved (volume 0): the Mullins
        softening, the branch and a burst are those of the actuator that lived through it."""
        v = np.concatenate([np.asarray(history_ul, float), [0.0]])
        self.respond_volume(v, np.zeros(v.size))

    def thresholds(self) -> tuple[float, float]:
        """Isobaric (p_max, p_min) now, with softening, drift and load (kPa)."""
        s = self.scale()
        pmax, pmin = self.curve.p_max * s, self.curve.p_min * s
        if self.load_n:
            v1 = self.curve.v_at_pressure(self.curve.p_max, 0)
            v2 = self.curve.v_at_pressure(self.curve.p_min, self.curve.n_branches - 1)
            _, _, d1 = self.curve.evaluate(np.array([v1]), np.array([0]))
            _, _, d2 = self.curve.evaluate(np.array([v2]), np.array([self.curve.n_branches - 1]))
            pmax += 1000.0 * self.load_n * float(d1[0])
            pmin += 1000.0 * self.load_n * float(d2[0])
        return pmax, pmin

    def respond_pressure(self, p: np.ndarray) -> np.ndarray:
        """Extended state (bool) along a line-pressure history under pressure control."""
        if self.burst:
            return np.zeros(p.size, bool)
        pmax, pmin = self.thresholds()
        up = p > pmax
        dn = p < pmin
        idx = np.where(up | dn, np.arange(p.size), -1)
        np.maximum.accumulate(idx, out=idx)
        init = self.branch == self.curve.n_branches - 1
        ext = np.where(idx >= 0, up[np.maximum(idx, 0)], init)
        seq = np.concatenate([[init], ext])
        self.cycles += int(np.count_nonzero(seq[1:] & ~seq[:-1]))
        self.branch = self.curve.n_branches - 1 if ext[-1] else 0
        if self.burst_kpa is not None and np.any(p > self.burst_kpa):
            self.burst = True
        return ext


@dataclass
class SupplyLine:
    """Pressure line behind the proportional valve: first-order lag, slew limit, range.

    ``setpoint`` is what the valve is told (kPa); ``stuck`` freezes the output (fault).
    """

    tau_s: float = 0.05
    slew_kpa_s: float = 400.0
    max_kpa: float = 200.0
    pressure: float = 0.0
    setpoint: float = 0.0
    stuck: bool = False

    def run(self, t: np.ndarray, t_prev: float) -> np.ndarray:
        """Line pressure at times ``t`` (ascending), continuing from time ``t_prev``.

        Closed form for a constant setpoint: exponential approach, with the excursion from the
        start limited to ``slew_kpa_s * elapsed``.
        """
        p0 = self.pressure
        if self.stuck or t.size == 0:
            return np.full(t.size, p0)
        target = min(max(self.setpoint, 0.0), self.max_kpa)
        el = np.maximum(t - t_prev, 0.0)
        free = target + (p0 - target) * np.exp(-el / self.tau_s)
        lim = self.slew_kpa_s * el
        out = p0 + np.clip(free - p0, -lim, lim)
        self.pressure = float(out[-1])
        return out


def air_compliance_volume(p_kpa: np.ndarray, air_ul: float) -> np.ndarray:
    """Volume (µL) absorbed by trapped air compressed isothermally to gauge pressure p."""
    if air_ul <= 0:
        return np.zeros_like(p_kpa)
    return air_ul * (1.0 - P_ATM_KPA / (P_ATM_KPA + np.maximum(p_kpa, -0.9 * P_ATM_KPA)))


class LineHistory:
    """The supply line's pressure as a function of time, kept long enough to be asked later.

    Consumers ask at their own pace and out of step with each other: the DAQ asks for a block
    of past sample times after the clock has moved over it, the key contacts at every clock
    advance. So the line is not advanced in place: it keeps the history of what the valve was
    told as segments, and :meth:`pressure_at` evaluates any time that is still kept.

    A segment is a constant setpoint from a software write (the closed form of
    :class:`SupplyLine`: lag and slew limit), or a hardware-timed waveform from an analog
    output task (the lag through the same first-order filter at the output's sample clock,
    one ``lfilter`` per waveform; the slew limit is checked and, where a waveform's steps
    exceed it, followed sample by sample).
    """

    KEEP_S = 900.0  # history older than this is dropped (the longest DAQ block is far shorter)

    def __init__(self, tau_s: float = 0.05, slew_kpa_s: float = 400.0,
                 max_kpa: float = 200.0, t0: float = 0.0) -> None:
        self.model = SupplyLine(tau_s=tau_s, slew_kpa_s=slew_kpa_s, max_kpa=max_kpa)
        # (t_start, p_start, setpoint or None, wave or None); wave = (dt, knots_p, knots_u)
        self._segs: list[tuple] = [(float(t0), 0.0, 0.0, None)]
        self.setpoint = 0.0
        self.stuck_since: float | None = None

    def _clip(self, u):
        return np.clip(u, 0.0, self.model.max_kpa)

    def set(self, t: float, setpoint: float) -> None:
        """The valve is told ``setpoint`` (kPa) at time ``t`` (ignored once stuck)."""
        if self.stuck_since is not None:
            return
        self.setpoint = float(setpoint)
        p = float(self.pressure_at(np.array([t]))[0])
        self._cut(t)
        self._segs.append((float(t), p, float(self._clip(setpoint)), None))
        self._prune(t)

    def stick(self, t: float, hold_kpa: float | None) -> None:
        """From ``t`` the valve ignores commands: holds ``hold_kpa`` or, if None, the line
        stays where it is."""
        if self.stuck_since is not None:
            return
        p = float(self.pressure_at(np.array([t]))[0])
        self._cut(t)
        if hold_kpa is None:
            self._segs.append((float(t), p, None, None))
        else:
            self._segs.append((float(t), p, float(self._clip(hold_kpa)), None))
            self.setpoint = float(hold_kpa)
        self.stuck_since = float(t)

    def wave(self, t: float, dt: float, u_period: np.ndarray, samples: int) -> float:
        """A hardware-timed output from ``t``: ``u_period`` (kPa) regenerated at one value per
        ``dt`` s for ``samples`` values, then held at the last. Returns when it ends (s)."""
        if self.stuck_since is not None:
            return t
        u = self._clip(np.resize(np.asarray(u_period, float), samples))
        p0 = float(self.pressure_at(np.array([t]))[0])
        self._cut(t)
        knots = self._filter(p0, u, dt)
        self._segs.append((float(t), p0, None, (float(dt), knots, u)))
        t_end = float(t) + samples * dt
        self._segs.append((t_end, float(knots[-1]), float(u[-1]), None))
        self.setpoint = float(u[-1])
        self._prune(t)
        return t_end

    def _filter(self, p0: float, u: np.ndarray, dt: float) -> np.ndarray:
        """Pressure at every sample-clock tick (len(u) + 1 values) of a zero-order-hold
        input through the lag, slew-limited."""
        from scipy.signal import lfilter

        a = np.exp(-dt / self.model.tau_s)
        knots = np.empty(u.size + 1)
        knots[0] = p0
        knots[1:], _ = lfilter([1.0 - a], [1.0, -a], u, zi=[a * p0])
        lim = self.model.slew_kpa_s * dt
        if np.any(np.abs(np.diff(knots)) > lim * (1 + 1e-9)):
            for k in range(u.size):  # a step beyond the slew limit: the exact path, slowly
                free = u[k] + (knots[k] - u[k]) * a
                knots[k + 1] = knots[k] + np.clip(free - knots[k], -lim, lim)
        return knots

    def cancel(self, t: float) -> None:
        """A running waveform stops at ``t``: the output holds the value it had."""
        for i in range(len(self._segs) - 1, -1, -1):
            t0, p0, u, wave = self._segs[i]
            if t0 <= t:
                if wave is not None:
                    dt, knots, uu = wave
                    k = min(int((t - t0) / dt), uu.size - 1)
                    p = float(self.pressure_at(np.array([t]))[0])
                    del self._segs[i + 1:]
                    self._segs.append((float(t), p, float(uu[k]), None))
                    self.setpoint = float(uu[k])
                return

    def _cut(self, t: float) -> None:
        """Drop segments that start at or after ``t`` (a command replaces what was planned)."""
        while len(self._segs) > 1 and self._segs[-1][0] >= t:
            self._segs.pop()

    def _prune(self, t: float) -> None:
        while len(self._segs) > 2 and self._segs[1][0] < t - self.KEEP_S:
            self._segs.pop(0)

    def pressure_at(self, t: np.ndarray) -> np.ndarray:
        """Line pressure (kPa) at ascending times ``t`` (s)."""
        t = np.asarray(t, float)
        out = np.empty(t.size)
        if t.size == 0:
            return out
        starts = [s[0] for s in self._segs]
        idx = np.maximum(np.searchsorted(starts, t, side="right") - 1, 0)
        for i in range(int(idx[0]), int(idx[-1]) + 1):
            m = idx == i if idx[0] != idx[-1] else slice(None)
            tt = t[m]
            if tt.size == 0:
                continue
            t0, p0, u, wave = self._segs[i]
            if wave is not None:
                dt, knots, uu = wave
                k = np.clip(((tt - t0) / dt).astype(np.int64), 0, uu.size - 1)
                el = tt - (t0 + k * dt)
                a = np.exp(-np.maximum(el, 0.0) / self.model.tau_s)
                out[m] = uu[k] + (knots[k] - uu[k]) * a
            elif u is None:
                out[m] = p0
            else:
                self.model.pressure, self.model.setpoint, self.model.stuck = p0, u, False
                out[m] = self.model.run(tt, t0)
        return out
