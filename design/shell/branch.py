"""Following the shell off the axisymmetric path (issue #9, part 2).

Where a stroke of the axisymmetric cycle loses stability to a Fourier mode n before its
pressure extremum (:func:`.model.admissible` ends it with "mode n=N"), a real shell leaves the
axisymmetric branch there. :func:`follow` traces the branch it takes instead, in the coupled
model (:mod:`._coupled`) with the harmonics 0, n, 2n, ..., from the last recorded state
at least ``LEAD`` r_o^3 before the loss. The bifurcation is unfolded by a small imperfection
in the critical mode's shape (a dead load, :meth:`._coupled.CoupledModel.seed`, of size ``SEED`` = r_o / 1000, the
paper's cap shift of S4.2), so that the continuation follows a smooth path rather than
switching branches at a singular point. The thresholds are read off the traced branch as
the axisymmetric model reads its own: p_max the first pressure maximum of inflation, p_min
the lowest minimum of deflation before its last snap (deflation is followed through its
snaps, at most ``MAX_SNAPS``; where the limit ends it, whether it had come back to the
inflation branch is not checked).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ._coupled import CoupledModel
from .model import (Curve, ShellModel, SolverError, _lowest_minimum, _newton_step, _peaks,
                    _refined, _State, _Tracer)

SEED = 1e-3  # imperfection size / r_o (S4.2: the cap shifted by r_o / 1000)
MAX_SNAPS = 4  # snaps a followed deflation stroke may make before it is called off
LEAD = 0.03  # the trace starts this far (volume / r_o^3) before the loss of stability


@dataclass
class Branch:
    """A stroke followed off the axisymmetric path in the coupled model."""

    stroke: str  # "infl" or "defl"
    mode: int  # the Fourier mode the axisymmetric path lost stability to
    harmonics: tuple
    v: np.ndarray  # added volume, mm^3, from the seeded state on
    p: np.ndarray  # pressure, kPa
    amplitude: np.ndarray  # largest nodal displacement of the harmonics k >= 1, mm
    p_threshold: float | None  # kPa: the first extremum, or where the branch ends
    v_threshold: float | None  # mm^3 added
    end: str  # "extremum", "snap" (deflation: where the last snap started), "turn", "stuck",
    # "end of stroke"
    seeded_at: float  # added volume of the state the trace started from, mm^3
    seconds: float
    steps: int
    newton: int
    states: list | None = None  # (x, p, V absolute) in the coupled model's dofs
    # where the traced path's stability at fixed volume changed without a turn: (added
    # volume mm^3, p kPa, sign after); a trace that jumped onto an unstable branch shows here
    bifurcations: list = field(default_factory=list)
    snaps: list = field(default_factory=list)  # (added volume mm^3, p kPa) at each snap's start


def follow(model: ShellModel, curve: Curve, stroke: str, *, harmonics: tuple | None = None,
           seed: float = SEED, ds_volume: float = 0.05, tol: float = 1e-8,
           max_steps: int = 600, keep_states: bool = False) -> Branch:
    """Trace ``stroke`` ("infl", "defl") of ``curve`` (from ``simulate(model, modes=...,
    keep_states=True)``) off the axisymmetric path where it loses stability to a mode.
    Inflation: to its first pressure maximum (and 5 % of the stroke's pressure range past
    it) or to where it turns in volume; p_max is that maximum. Deflation: through its snaps
    (each simulated as :meth:`.model._Tracer.snap` does, landing on a stable equilibrium, at
    most ``MAX_SNAPS``) to the stroke's end; p_min is its lowest minimum before its last
    snap. ``harmonics``: default 0, n, 2n, 3n for mode n."""
    if stroke not in ("infl", "defl"):
        raise ValueError(f"stroke {stroke!r}: infl or defl")
    if curve.states is None:
        raise ValueError("follow() needs the states: simulate(..., keep_states=True)")
    if stroke not in curve.asym:
        raise ValueError(f"the {stroke} stroke does not lose stability to a mode "
                         f"(modes checked: {curve.modes or 'none'})")
    t0 = time.perf_counter()
    n, va, _ = curve.asym[stroke]
    d = curve.infl if stroke == "infl" else curve.defl
    sign = 1.0 if stroke == "infl" else -1.0
    # the last recorded state at least LEAD before the loss: closer, the mode is so soft
    # that Newton from the seeded state is ill-conditioned
    before = np.flatnonzero(sign * (va - d["v"]) >= LEAD * model.g.ro_mm ** 3)
    k0 = int(before[-1]) if before.size else 0
    hs = tuple(harmonics or (0, n, 2 * n, 3 * n))
    C = CoupledModel(model, hs)
    u0 = curve.states[stroke][k0]
    x0, p0, v0 = u0.ravel()[model.dof1], float(d["p"][k0]), float(d["v"][k0]) + curve.v0
    C.seed(n, seed * model.g.ro_mm, u0, p0)
    T = _Tracer(C, ds_volume, tol, 8)
    s = _settle(T, C, C.embed(x0), p0, v0)
    if s is None:
        raise SolverError(f"the seeded state at V/r_o^3 = {d['v'][k0] / T.ro3:.4f} did not "
                          "converge to a stable equilibrium")
    span = max(float(np.ptp(d["p"])), 1e-3 * T.G)
    end_v = float(d["v"][-1])  # the axisymmetric stroke's last volume

    def done(st: _State, ps: list) -> bool:
        if sign * (st.v - curve.v0 - end_v) >= 0:
            return True
        q = sign * np.asarray(ps)
        # inflation ends past its first maximum; deflation goes on to the stroke's end
        return stroke == "infl" and q.size > 3 and q.max() - q[-1] > 0.05 * span

    b = _stroke(T, C, s, curve, stroke, int(n), hs, done, through=stroke == "defl",
                max_steps=max_steps, keep_states=keep_states)
    b.seeded_at, b.seconds = float(d["v"][k0]), time.perf_counter() - t0
    return b


def _stroke(T: _Tracer, C: CoupledModel, s: _State, curve: Curve, stroke: str, n: int,
            hs: tuple, done, *, through: bool, max_steps: int, keep_states: bool):
    """Trace from s in the stroke's direction until done(state, pressures so far), through
    the stroke's snaps if ``through``; read its threshold (the Branch's timing is the
    caller's)."""
    sign = 1.0 if stroke == "infl" else -1.0
    steps0, newton0 = T.steps, T.newton
    vs, ps, amp, kept, snaps = [s.v - curve.v0], [s.p], [C.amplitude(s.x)], [], []
    start = s.v - curve.v0

    def record(st: _State):
        vs.append(st.v - curve.v0)
        ps.append(st.p)
        amp.append(C.amplitude(st.x))
        if keep_states:
            kept.append((st.x.copy(), st.p, st.v))

    event = None
    while True:
        tan = T.tangent(s, sign)
        s, tan, event = T.segment(s, tan, lambda st, t: done(st, ps), max_steps, record)
        if event is None or not through or len(snaps) >= MAX_SNAPS:
            break
        # the snap lands on a stable equilibrium (stable in every harmonic traced) and the
        # stroke goes on from there, as the experiment's does
        snaps.append((s.v - curve.v0, s.p))
        s = T.snap(s, sign * 0.02 * T.ro3)
        record(s)
    v, p = np.array(vs), np.array(ps)
    p_t = v_t = None
    end = {"turn": "turn", "stuck": "stuck"}.get(event, "end of stroke")
    if stroke == "infl":
        q = p
        for i in _peaks(q):
            if q[i] - q[0] > 1e-4 * T.G:
                _, v_t, p_t = _refined(v, q, i, 1)
                end = "extremum"
                break
    else:
        # p_min as the axisymmetric model reads it: the lowest minimum before the stroke's
        # last snap (its snap back to the inflation branch), else where that snap started
        low = _lowest_minimum(v, p, snaps[-1][0] if snaps else None)
        if low is not None:
            _, v_t, p_t = low
            end = "extremum"
        elif snaps:
            (v_t, p_t), end = snaps[-1], "snap"
    if p_t is None:
        p_t, v_t = float(p[-1]), float(v[-1])
    return Branch(stroke, n, hs, v, p, np.array(amp), float(p_t), float(v_t), end,
                  float(start), 0.0, T.steps - steps0, T.newton - newton0,
                  kept if keep_states else None,
                  [(v_ - curve.v0, p_, sg) for v_, p_, sg in T.bifurcations], snaps)


def _settle(T: _Tracer, C: CoupledModel, x: np.ndarray, p: float, v: float) -> _State | None:
    """Static Newton at volume v from (x, p) in the seeded model: the equilibrium, if it
    converges to one that is stable at fixed volume, else None."""
    x = x.copy()
    for _ in range(2 * T.max_iter):
        R = C.residual(x, p)
        if not np.all(np.isfinite(R)):
            return None
        c1 = C.volume() - v
        du, dp, _, stability = _newton_step(C.linearise(x, p), T.fixed, -c1, 0.0)
        if T._err(R, c1) < T.tol:
            return _State(x, p, v) if stability() > 0 else None
        x += du
        p += dp
    return None
