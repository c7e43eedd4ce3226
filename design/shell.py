"""Axisymmetric finite-element model of the conical-shell actuator (S4), volume controlled.

felupe supplies the continuum: axisymmetric biquadratic (Q9) elements with a mixed u-p
formulation of a nearly incompressible neo-Hookean (or Ogden) solid, and a follower pressure on
the cavity. On top of it we solve the volume-controlled problem: the cavity volume V is
prescribed and the pressure p is its Lagrange multiplier, so p_max and p_min are ordinary
extrema of p(V) rather than the limit points that defeat pressure control. Each stroke is
traced by pseudo-arclength continuation in (u, p, V) with a secant predictor that keeps the
path's orientation; at a turning point in V (an isochoric snap, where a volume-controlled
experiment jumps) the snap itself is simulated (light mass, damping, Newmark) until the shell
rests on the next branch. Every point is an equilibrium to a stated residual tolerance.

Units: mm, kPa, mm^3 (= µL). Results are returned normalised: p/G, V/r_o^3, y/r_o.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .geometry import Geometry, GeometryError, mesh

MODEL_VERSION = "shell-1"  # bump when a change alters results (the study cache keys on it)


class SolverError(RuntimeError):
    """The path could not be traced; the message says where and why."""


@dataclass(frozen=True)
class Material:
    """Initial shear modulus G (kPa) and the model: neo-Hooke, or Ogden (eq. 5) with
    coefficients mu_k (kPa) and alpha_k; bulk modulus = bulk_ratio * G (near incompressible)."""

    g_kpa: float = 1.0
    model: str = "neo-hooke"
    ogden_mu: tuple = ()
    ogden_alpha: tuple = ()
    bulk_ratio: float = 5000.0

    def umat(self):
        import felupe as fem

        if self.model == "neo-hooke":
            return fem.NeoHooke(mu=self.g_kpa)
        if self.model == "ogden":
            if not self.ogden_mu or len(self.ogden_mu) != len(self.ogden_alpha):
                raise GeometryError("Ogden needs as many mu_k as alpha_k")
            g0 = sum(m * a for m, a in zip(self.ogden_mu, self.ogden_alpha)) / 2
            if not math.isclose(g0, self.g_kpa, rel_tol=0.01):
                raise GeometryError(f"Ogden coefficients give an initial shear modulus "
                                    f"sum(mu_k alpha_k)/2 = {g0:.6g} kPa, not G = {self.g_kpa} kPa")
            return fem.Hyperelastic(fem.ogden, mu=list(self.ogden_mu),
                                    alpha=list(self.ogden_alpha))
        raise GeometryError(f"unknown material model {self.model!r}: neo-hooke or ogden")


@dataclass
class Curve:
    """A simulated volume-controlled cycle: inflation and deflation strokes (added volume)."""

    geometry: Geometry
    material: Material
    infl: dict  # "p" (kPa), "v" (mm^3 added), "y" (mm), "u" (mJ) along the inflation stroke
    defl: dict  # the same along the deflation stroke, from the largest volume back to zero
    v0: float  # cavity volume of the stress-free state, mm^3
    v_snap_infl: float | None  # isochoric threshold on inflation (first turning in V), mm^3
    v_snap_defl: float | None  # ... on deflation: the snap back to the inflation branch
    closure_error: float  # |p| / G and |V| / r_o^3 left when deflation is back at V = 0
    seconds: float
    steps: int
    newton: int
    notes: list = field(default_factory=list)


class ShellModel:
    """One actuator geometry on one mesh, ready to trace."""

    def __init__(self, g: Geometry, material: Material = Material(), *, n_thick: int = 4,
                 aspect: float = 1.5):
        import felupe as fem

        self.g, self.material = g, material
        m = mesh(g, n_thick=n_thick, aspect=aspect)
        self.landmarks = m.landmarks
        # felupe's axisymmetric fields take x_1 as the axis and x_2 as the radius: swap (r, z)
        # and reverse the node order to keep the cells counter-clockwise
        fm = fem.Mesh(m.points[:, ::-1].copy(), m.cells[:, ::-1].copy(), "quad")
        fm = fm.add_midpoints_edges().add_midpoints_faces()
        self.fmesh = fm
        region = fem.RegionBiQuadraticQuad(fm)
        self.u = fem.FieldAxisymmetric(region, dim=2)
        self.field = fem.FieldContainer([self.u])
        rz = fm.points[:, ::-1]
        self.rz = rz
        tol = 1e-9 * g.ro_mm
        base = (np.abs(rz[:, 1]) < tol) & (rz[:, 0] > g.ro_mm - tol)
        axis = np.abs(rz[:, 0]) < tol
        bounds = {"base": fem.Boundary(self.u, mask=base),
                  "axis": fem.Boundary(self.u, mask=axis, skip=(1, 0))}  # u_r = 0 on the axis
        self.dof0, self.dof1 = fem.dof.partition(self.field, bounds)
        self.solid = fem.SolidBodyNearlyIncompressible(
            material.umat(), self.field, bulk=material.bulk_ratio * material.g_kpa)
        inner = self._inner_boundary(rz)
        self.path_nodes = inner
        mask = np.zeros(len(rz), bool)
        mask[inner] = True
        rp = fem.RegionBiQuadraticQuadBoundary(fm, mask=mask, ensure_3d=True)
        self.field_p = fem.FieldContainer([fem.FieldAxisymmetric(rp, dim=2)])
        self.pressure = fem.SolidBodyPressure(self.field_p)
        top = axis & (np.abs(rz[:, 1] - m.landmarks["zct"]) < tol)
        self.apex = int(np.flatnonzero(top)[0])
        self.n = self.dof1.size
        self.njac = 0
        self._fem = fem

    def _inner_boundary(self, rz):
        """Cavity boundary nodes in order: wall (upwards), cone (inwards), cap (to the axis)."""
        L = self.landmarks
        tol = 1e-7 * self.g.ro_mm
        r, z = rz[:, 0], rz[:, 1]
        wall = np.flatnonzero((np.abs(r - L["ro"]) < tol) & (z <= L["zw"] + tol))
        zline = L["zw"] - (L["ro"] - r) * L["tn"]
        cone = np.flatnonzero((np.abs(z - zline) < tol) & (r >= L["rl"] - tol))
        cap = np.flatnonzero((np.abs(z - L["zcb"]) < tol) & (r <= L["rl"] + tol))
        wall = wall[np.argsort(z[wall])]
        cone = cone[np.argsort(-r[cone])]
        cap = cap[np.argsort(-r[cap])]
        return np.concatenate([wall, cone[1:], cap[1:]])

    # --- state ---------------------------------------------------------------------------
    def _set(self, x: np.ndarray) -> None:
        self.u.values.ravel()[self.dof1] = x
        # SolidBodyNearlyIncompressible linearises its element pressure and volume ratio about
        # the state it last evaluated; reset that to this state, so that the residual is a
        # function of u alone (a continuation visits states out of order)
        st = self.solid.results.state
        st.u[:] = self.u.values
        st.F = self.field.extract()

    def residual(self, x: np.ndarray, p: float) -> np.ndarray:
        """Out-of-balance force of the free dofs at displacement x and pressure p (kPa)."""
        self._set(x)
        self.pressure.update(p)
        r = self._fem.tools.fun([self.solid, self.pressure], self.field)
        return np.asarray(r).ravel()[self.dof1]

    def tangent(self, x: np.ndarray, p: float):
        """(dR/du, dR/dp, dV/du) at the state last passed to :meth:`residual`."""
        self.pressure.update(p)
        K = self._fem.tools.jac([self.solid, self.pressure], self.field).tocsr()
        self.njac += 1
        g = self.load_vector()
        return K[self.dof1][:, self.dof1], -g, g

    def load_vector(self) -> np.ndarray:
        """d(work of a unit pressure)/du = dV/du (virtual work), free dofs."""
        self.pressure.update(1.0)
        f = self.pressure.assemble.vector(field=self.field_p)
        f = np.asarray(f.todense()).ravel() * self.pressure.assemble.multiplier
        return -f[self.dof1]

    def volume(self, x: np.ndarray | None = None) -> float:
        """Cavity volume (mm^3): V = integral of pi r^2 dz along the deformed inner boundary,
        exact for the quadratic element edges (3-point Gauss)."""
        if x is not None:
            self.u.values.ravel()[self.dof1] = x
        X = self.fmesh.points + self.u.values  # (z, r)
        r, z = X[self.path_nodes, 1], X[self.path_nodes, 0]
        ra, rm, rb = r[0:-2:2], r[1:-1:2], r[2::2]
        za, zm, zb = z[0:-2:2], z[1:-1:2], z[2::2]
        vol = 0.0
        for xi, w in ((-math.sqrt(0.6), 5 / 9), (0.0, 8 / 9), (math.sqrt(0.6), 5 / 9)):
            n0, n1, n2 = xi * (xi - 1) / 2, 1 - xi * xi, xi * (xi + 1) / 2
            d0, d1, d2 = xi - 0.5, -2 * xi, xi + 0.5
            rr = n0 * ra + n1 * rm + n2 * rb
            dz = d0 * za + d1 * zm + d2 * zb
            vol += w * float(np.sum(np.pi * rr * rr * dz))
        return vol

    def apex_y(self) -> float:
        """Axial displacement of the cap's top on the axis (mm)."""
        return float(self.u.values[self.apex, 0])


def _factor(K):
    """Sparse LU of a stiffness matrix: symmetric mode (minimum degree on K + K^T, diagonal
    pivots), twice as fast as the general ordering here; the general one where it fails.
    Newton's convergence test is on the nonlinear residual, so a less accurate factor can
    only cost iterations, never a wrong equilibrium."""
    Kc = K.tocsc()
    try:
        return spla.splu(Kc, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                         options={"SymmetricMode": True})
    except RuntimeError:
        return spla.splu(Kc)


class _Bordered:
    """Solver for [[K, fp, 0], [g, 0, -1], [c_u, c_p, c_v]] [du, dp, dv] = rhs.

    K is factorised once (sparse LU) and the two border rows are eliminated (Keller's bordering
    algorithm), so one factorisation serves several right-hand sides (the chord iterations of
    a corrector). K alone is singular only exactly at a pressure extremum; there the full
    bordered matrix is factorised instead.
    """

    def __init__(self, K, fp, g, c):
        n = self.n = K.shape[0]
        self.fp, self.g, self.c = fp, g, c
        self.lu = self.full = None
        try:
            self.lu = _factor(K)
            self.a = self.lu.solve(fp)
            ga, ca = g @ self.a, c[:n] @ self.a
            self.M = np.array([[-ga, -1.0], [c[n] - ca, c[n + 1]]])
            if not (np.all(np.isfinite(self.a)) and np.linalg.cond(self.M) < 1e12):
                self.lu = None
        except RuntimeError:  # K exactly singular
            self.lu = None
        if self.lu is None:
            A = sp.bmat([[K, sp.csr_matrix(fp[:, None]), None],
                         [sp.csr_matrix(g[None, :]), None, sp.csr_matrix([[-1.0]])],
                         [sp.csr_matrix(c[None, :n]), sp.csr_matrix([[c[n]]]),
                          sp.csr_matrix([[c[n + 1]]])]], format="csc")
            self.full = spla.splu(A)

    def solve(self, rhs):
        if self.full is not None:
            return self.full.solve(rhs)
        n = self.n
        b = self.lu.solve(rhs[:n])
        r2 = np.array([rhs[n] - self.g @ b, rhs[n + 1] - self.c[:n] @ b])
        dp, dv = np.linalg.solve(self.M, r2)
        return np.r_[b - self.a * dp, dp, dv]


@dataclass
class _State:
    x: np.ndarray
    p: float
    v: float  # absolute cavity volume


class _Tracer:
    """Pseudo-arclength continuation and damped snaps on one model (counts its work)."""

    def __init__(self, model: ShellModel, ds_volume: float, tol: float, max_iter: int):
        self.m = model
        g = model.g
        self.G = model.material.g_kpa
        self.ro3 = g.ro_mm ** 3
        self.force = self.G * g.ro_mm ** 2
        n = self.n = model.n
        self.w = np.ones(n + 2)
        self.w[:n] = 1.0 / (g.ro_mm * math.sqrt(n))
        self.w[n] = 1.0 / (0.05 * self.G)
        self.w[n + 1] = 1.0 / self.ro3
        self.ds_max = ds_volume
        self.tol = tol
        self.max_iter = max_iter
        self.steps = 0
        self.newton = 0

    def _err(self, R, c1):
        return max(np.linalg.norm(R, np.inf) / self.force, abs(c1) / self.ro3)

    def tangent(self, s: _State, direction: float) -> np.ndarray:
        """Unit tangent at s (weighted norm) whose volume component has the sign given."""
        m, n = self.m, self.n
        m.residual(s.x, s.p)
        K, fp, g = m.tangent(s.x, s.p)
        c = np.zeros(n + 2)
        c[n + 1] = 1.0
        t = _Bordered(K, fp, g, c).solve(np.r_[np.zeros(n), 0.0, direction])
        return t / np.linalg.norm(t * self.w)

    def segment(self, s: _State, tan: np.ndarray, stop, max_steps: int, record):
        """Follow the path from s along tan until stop(state, tangent) is true or the volume
        turns (returns the state, its tangent and whether it ended at a turning point)."""
        m, n, w = self.m, self.n, self.w
        ds = 0.5 * self.ds_max
        for _ in range(max_steps):
            self.steps += 1
            xs = np.r_[s.x, s.p, s.v]
            for _attempt in range(16):
                trial = xs + ds * tan
                xi, pi, vi = trial[:n].copy(), trial[n], trial[n + 1]
                cw = tan * w * w
                ok = False
                its = 0
                nfact = 0
                for its in range(1, 2 * self.max_iter + 1):
                    R = m.residual(xi, pi)
                    if not np.all(np.isfinite(R)):
                        break  # an element turned inside out: retry with a shorter step
                    c1 = m.volume(xi) - vi
                    c2 = float(np.dot(cw, np.r_[xi, pi, vi] - xs)) - ds
                    if max(self._err(R, c1), abs(c2)) < self.tol:
                        ok = True
                        break
                    # a full Newton step: measured faster here than chord steps on one
                    # factorisation, because quadratic convergence lets the steps grow
                    nfact += 1
                    K, fp, g = m.tangent(xi, pi)
                    try:
                        d = _Bordered(K, fp, g, cw).solve(-np.r_[R, c1, c2])
                    except (RuntimeError, np.linalg.LinAlgError):
                        break
                    if not np.all(np.isfinite(d)):
                        break
                    xi += d[:n]
                    pi += d[n]
                    vi += d[n + 1]
                self.newton += its
                if ok:
                    break
                ds *= 0.5
                if ds < 1e-7:
                    raise SolverError(
                        f"no convergence at V/r_o^3 = {s.v / self.ro3:.4f} (absolute), "
                        f"p/G = {s.p / self.G:.4f}: the step size fell below 1e-7")
            new = np.r_[xi, pi, vi] - xs
            new /= np.linalg.norm(new * w)
            turned = np.sign(new[n + 1]) != np.sign(tan[n + 1])
            s = _State(xi, pi, vi)
            if turned:
                return s, new, True
            record(s)
            tan = new
            if stop(s, tan):
                return s, tan, False
            ds = min(self.ds_max, ds * (1.6 if nfact <= 3 else (1.0 if nfact <= 5 else 0.5)))
        raise SolverError(f"segment not complete after {max_steps} steps "
                          f"(p/G = {s.p / self.G:.4f})")

    def snap(self, s: _State, dv: float, max_steps: int = 2000) -> _State:
        """The isochoric snap from the turning point s, simulated: the volume moves on by dv
        (a ramp over 20 time units) and the shell, given a small mass and damping, moves
        dynamically (Newmark, with numerical dissipation) until it rests; a static Newton
        solve at that volume finishes it. The time step halves when a step fails (an element
        turning inside out, Newton not converging) and grows after a success."""
        m, n = self.m, self.n
        beta, gamma = 0.3025, 0.6  # Newmark with numerical damping of high frequencies
        m.residual(s.x, s.p)
        K, fp, g = m.tangent(s.x, s.p)
        mass = 1e-3 * np.abs(K.diagonal())  # light: quasi-static until the fold lets go
        damping = 0.1
        M = sp.diags(mass)
        u, p = s.x.copy(), s.p
        vel = np.zeros(n)
        acc = np.zeros(n)
        t, dt, ramp = 0.0, 1.0, 20.0
        for _ in range(max_steps):
            vt = s.v + dv * min(1.0, (t + dt) / ramp)
            un, pn, ok = u.copy(), p, False
            for _it in range(10):
                a_new = (un - u - dt * vel) / (beta * dt * dt) - (0.5 - beta) / beta * acc
                v_new = vel + dt * ((1 - gamma) * acc + gamma * a_new)
                R = m.residual(un, pn)
                if not np.all(np.isfinite(R)):
                    break
                Fd = mass * (a_new + damping * v_new) + R
                c1 = m.volume(un) - vt
                if self._err(Fd, c1) < 100 * self.tol:  # the motion needs no more; rest does
                    ok = True
                    break
                K, fp, g = m.tangent(un, pn)
                self.newton += 1
                J = K + M * (1 / (beta * dt * dt) + damping * gamma / (beta * dt))
                A = sp.bmat([[J, sp.csr_matrix(fp[:, None])],
                             [sp.csr_matrix(g[None, :]), None]], format="csc")
                try:
                    d = spla.splu(A).solve(-np.r_[Fd, c1])
                except RuntimeError:
                    break
                un += d[:n]
                pn += d[n]
            if not ok:
                dt *= 0.5
                if dt < 1e-6:
                    raise SolverError(f"the snap from V/r_o^3 = {s.v / self.ro3:.4f} (absolute) "
                                      "failed: the time step fell below 1e-6")
                continue
            u, p, vel, acc, t = un, pn, v_new, a_new, t + dt
            dt = min(1.3 * dt, 200.0)
            # near enough to rest for Newton's method to finish it (its basin is the branch
            # the dynamics has settled on)
            if t > ramp and np.linalg.norm(vel) * dt < 1e-3 * m.g.ro_mm and \
                    self._err(m.residual(u, p), 0.0) < 1e4 * self.tol:
                break
        else:
            raise SolverError(f"the snap from V/r_o^3 = {s.v / self.ro3:.4f} (absolute) did not "
                              f"come to rest in {max_steps} time steps")
        # static equilibrium at the final volume
        vt = s.v + dv
        for _it in range(self.max_iter + 4):
            R = m.residual(u, p)
            c1 = m.volume(u) - vt
            if self._err(R, c1) < self.tol:
                return _State(u, p, vt)
            K, fp, g = m.tangent(u, p)
            self.newton += 1
            A = sp.bmat([[K, sp.csr_matrix(fp[:, None])], [sp.csr_matrix(g[None, :]), None]],
                        format="csc")
            d = spla.splu(A).solve(-np.r_[R, c1])
            u, p = u + d[:n], p + d[n]
        raise SolverError("the state the snap came to rest in is not a static equilibrium")


def simulate(model: ShellModel, *, ds_volume: float = 0.05, tol: float = 1e-8,
             max_iter: int = 8, max_steps: int = 1500, until: str = "cycle") -> Curve:
    """The volume-controlled cycle of S3.2 in the model.

    Each stroke is traced by pseudo-arclength continuation. Where the volume turns (an
    isochoric snap: ▶ on inflation, ◀ on deflation) the stroke leaves the branch the way the
    experiment does: the volume moves on by 0.02 r_o^3 while the shell, given a small mass and
    damping, moves dynamically until it rests on another branch (:meth:`_Tracer.snap`); the
    stroke goes on from there. Inflation stops 0.15 r_o^3 past its last snap (3 r_o^3 without
    one); deflation at zero added volume, where the pressure and volume left are the closure
    error. ``until="pmax"`` stops inflation once the pressure has fallen 5 % below its maximum
    (for studies of p_max alone).
    """
    t0 = time.perf_counter()
    T = _Tracer(model, ds_volume, tol, max_iter)
    ro3, G = T.ro3, T.G
    x = np.zeros(model.n)
    v0 = model.volume(x)
    rows = {"infl": [(0.0, 0.0, 0.0)], "defl": []}
    notes: list = []

    def rec(name):
        return lambda s: rows[name].append((s.p, s.v - v0, model.apex_y()))

    s = _State(x, 0.0, v0)
    tan = T.tangent(s, +1.0)
    peak = [0.0]

    def stop_inflation(st, t):
        peak[0] = max(peak[0], st.p)
        if until == "pmax" and st.p < 0.95 * peak[0]:
            return True
        return st.v >= v0 + 3.0 * ro3

    s, tan, turned = T.segment(s, tan, stop_inflation, max_steps, rec("infl"))
    if until == "pmax":
        turned = False
    v_snap_up = s.v - v0 if turned else None
    v_snap_down = None
    closure = float("nan")
    everted = None
    if turned:
        everted = T.snap(s, 0.02 * ro3)
    elif until == "cycle":
        # no fold in volume: volume-controlled deflation retraces the same equilibria
        notes.append("no turning point in volume up to 3 r_o^3: no isochoric snap; "
                     "deflation retraces inflation")
        rows["defl"] = rows["infl"][::-1]
        closure = 0.0
    if everted is not None:
        s = everted
        rows["infl"].append((s.p, s.v - v0, model.apex_y()))
        # on past the snap until the pressure is back above p_max (where the isobaric snap of a
        # pressure-controlled inflation lands: its stroke and volume jump) or 1 r_o^3 further
        v_end = s.v + 1.0 * ro3
        tan = T.tangent(s, +1.0)
        s, tan, turned = T.segment(s, tan, lambda st, t: st.v >= v_end or st.p >= 1.01 * peak[0],
                                   max_steps, rec("infl"))
        rows["defl"].append(rows["infl"][-1])
        while True:
            tan = T.tangent(s, -1.0)
            s, tan, turned = T.segment(s, tan, lambda st, t: st.v <= v0, max_steps, rec("defl"))
            if not turned:
                break
            v_snap_down = s.v - v0  # the last one returns to the inflation branch: ◀
            s = T.snap(s, -0.02 * ro3)
            rows["defl"].append((s.p, s.v - v0, model.apex_y()))
        d = rows["defl"]
        if len(d) >= 2 and d[-1][1] < 0 <= d[-2][1]:  # the last step overshot V = 0 a little
            a, b = d[-2], d[-1]
            f = a[1] / (a[1] - b[1])
            d[-1] = tuple(a[k] + f * (b[k] - a[k]) for k in range(3))
        closure = max(abs(d[-1][0]) / G, abs(d[-1][1]) / ro3)
    out = {}
    for name, r in rows.items():
        arr = np.array(r, dtype=float).reshape(-1, 3)
        p, v = arr[:, 0], arr[:, 1]
        u = np.r_[0.0, np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(v))] if p.size else p
        out[name] = {"p": p, "v": v, "y": arr[:, 2], "u": u}
    if out["defl"]["u"].size:
        out["defl"]["u"] = out["defl"]["u"] + out["infl"]["u"][-1]
    return Curve(model.g, model.material, out["infl"], out["defl"], v0, v_snap_up, v_snap_down,
                 closure, time.perf_counter() - t0, T.steps, T.newton, notes)


def thresholds(c: Curve) -> dict:
    """Normalised thresholds of a simulated cycle (None where the curve lacks them).

    The isobaric thresholds come from the same analysis as measured records (``analysis``,
    S5.1: the first prominent maximum on inflation, the first prominent minimum on deflation,
    each a quadratic apex), so a wiggle of the traced path is not taken for a snap; the
    isochoric thresholds are the turning points in volume where the simulated snaps started.
    The stroke is the apex travel of the isobaric snap on inflation (from p_max to where the
    everted branch regains p_max).
    """
    from snapbench.analysis.thresholds import AnalysisError, analyze

    G, ro = c.material.g_kpa, c.geometry.ro_mm
    out = {"p_max_over_g": None, "p_min_over_g": None, "v_max_over_ro3": None,
           "v_min_over_ro3": None, "stroke_pmax_over_ro": None, "v_pmax_over_ro3": None}
    v = np.r_[c.infl["v"], c.defl["v"][1:]]
    p = np.r_[c.infl["p"], c.defl["p"][1:]]
    y = np.r_[c.infl["y"], c.defl["y"][1:]]
    try:
        r = analyze(v, p, y=y, allie=np.r_[c.infl["u"], c.defl["u"][1:]], events=True)
    except AnalysisError:
        r = {}
    cyc = (r.get("cycles") or [{}])[0]
    if cyc.get("p_max_kpa") is not None:
        out["p_max_over_g"] = cyc["p_max_kpa"] / G
        first = next(e for e in r["strokes"][0]["events"] if e["kind"] == "isobaric")
        out["v_pmax_over_ro3"] = first["volume_ul"] / ro ** 3
    if cyc.get("p_min_kpa") is not None:
        out["p_min_over_g"] = cyc["p_min_kpa"] / G
    if cyc.get("dy_pmax_mm") is not None:
        out["stroke_pmax_over_ro"] = cyc["dy_pmax_mm"] / ro
    if c.v_snap_infl is not None:
        out["v_max_over_ro3"] = c.v_snap_infl / ro ** 3
    if c.v_snap_defl is not None:
        out["v_min_over_ro3"] = c.v_snap_defl / ro ** 3
    return out
