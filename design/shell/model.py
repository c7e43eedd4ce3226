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

from ._axisym import Compiled, Condensed, parity
from ._fourier import first_loss
from .geometry import (DEFAULT_ASPECT, DEFAULT_MESH, WALL_GROWTH, Geometry, GeometryError,
                       boundary_edges, mesh)

# bump when a change alters results (the study cache keys on it). shell-6: a snap stalled
# beside a soft mode lands (points that failed under shell-5 may complete; where no snap
# stalls, the results are shell-5's)
MODEL_VERSION = "shell-6"
# failed attempts to rest before a snap's stalled state is taken (the snaps that rest at the
# four published and six Table S5 points fail at most 3 times first: bench_shell_table_s5)
STALLED_RESTS = 50
MODES_3D = (1, 2, 3, 4)  # the Fourier modes a study checks (docs/shell-model.md: 3D stability)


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
    # "p" (kPa), "v" (mm^3 added), "y" (mm), "u" (elastic energy, mJ) on inflation, and
    # "fold": 1 where the cavity surface crosses itself (the model has no self-contact)
    infl: dict
    defl: dict  # the same along the deflation stroke, from the largest volume back to zero
    v0: float  # cavity volume of the stress-free state, mm^3
    v_snap_infl: float | None  # isochoric threshold on inflation (first turning in V), mm^3
    v_snap_defl: float | None  # ... on deflation: the snap back to the inflation branch
    closure_error: float  # |p| / G and |V| / r_o^3 left when deflation is back at V = 0
    seconds: float
    steps: int
    newton: int
    notes: list = field(default_factory=list)
    dy_snap: float | None = None  # apex travel in the first isochoric snap on inflation, mm
    # per stroke, where the path first loses stability to a non-axisymmetric Fourier mode:
    # (n, added volume mm^3, pressure kPa); only the modes simulate() was asked to check
    asym: dict = field(default_factory=dict)
    modes: tuple = ()  # the Fourier modes checked (asym is empty if none lost stability)
    strain_max: float = 0.0  # largest principal logarithmic strain of the recorded states
    # simulate(keep_states=True): per stroke, the nodal displacements (nnode, 2) as (z, r) in
    # mm of every recorded state, in the order of the stroke's rows
    states: dict | None = None
    # where strain_max is: (stroke "infl"/"defl", added volume mm^3, pressure kPa, and the
    # reference z, r (mm) of its cell's centre)
    strain_at: tuple | None = None
    # per stroke, the added volumes (mm^3) where each of its snaps started (the folds)
    snaps: dict = field(default_factory=dict)


class ShellModel:
    """One actuator geometry on one mesh, ready to trace."""

    def __init__(self, g: Geometry, material: Material = Material(), *,
                 n_thick: int = DEFAULT_MESH, aspect: float = DEFAULT_ASPECT,
                 wall_growth: float = WALL_GROWTH, backend: str = "auto",
                 linear_solver: str = "qdldl", rounded: bool = False):
        """``linear_solver``: "qdldl" (LDL^T of the condensed stiffness, compiled backend) or
        "superlu" (LU; the baseline benchmarks compare against). ``n_thick``, ``aspect``,
        ``wall_growth``, ``rounded`` (the hinge fillets): the mesh (:func:`geometry.mesh`)."""
        import felupe as fem

        self.g, self.material = g, material
        m = mesh(g, n_thick=n_thick, aspect=aspect, wall_growth=wall_growth, rounded=rounded)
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
        self._fem = fem
        if backend == "auto":
            backend = "compiled" if material.model == "neo-hooke" else "felupe"
        if backend not in ("compiled", "felupe"):
            raise GeometryError(f"unknown backend {backend!r}: auto, compiled or felupe")
        if backend == "compiled" and material.model != "neo-hooke":
            raise GeometryError("the compiled backend evaluates neo-Hooke only; "
                                "use backend='felupe' for Ogden")
        self.backend = backend
        if linear_solver not in ("qdldl", "superlu"):
            raise GeometryError(f"unknown linear solver {linear_solver!r}: qdldl or superlu")
        self.linear_solver = linear_solver
        # the same equations, evaluated in one compiled pass (design/_axisym.py)
        self._c = Compiled(self)

    def _inner_boundary(self, rz):
        """Cavity boundary nodes in order: wall (upwards), cone (inwards), cap (to the axis),
        walked along the mesh's boundary edges from the wall's clamped inner corner to the
        axis, with each quadratic edge's midpoint between its ends."""
        cells = self.fmesh.cells  # Q9 in felupe's order: corners 0-3, then edge k's midpoint
        tol = 1e-7 * self.g.ro_mm
        keys, first = boundary_edges(cells[:, :4])
        mids = cells[:, 4:8].reshape(-1)[first]
        edges = {(int(a), int(b)): int(m) for (a, b), m in zip(keys, mids)}
        nbr: dict = {}
        for a, b in edges:
            nbr.setdefault(a, []).append(b)
            nbr.setdefault(b, []).append(a)
        start = [k for k in nbr if abs(rz[k, 1]) < tol and abs(rz[k, 0] - self.g.ro_mm) < tol]
        path = []
        if len(start) == 1:
            cur = start[0]
            prev = next((k for k in nbr[cur] if abs(rz[k, 1]) < tol), None)  # the clamp
            path = [cur]
            while rz[cur, 0] > tol and len(path) < 2 * len(edges):
                nxt = [k for k in nbr[cur] if k != prev]
                if len(nxt) != 1:
                    break
                prev, cur = cur, nxt[0]
                path += [edges[(min(prev, cur), max(prev, cur))], cur]
        path = np.array(path, dtype=np.int64)
        if path.size < 3 or rz[path[-1], 0] > tol:
            raise SolverError(f"the cavity boundary of the mesh is not one chain of quadratic "
                              f"edges from the wall's base to the axis ({path.size} nodes): "
                              "a meshing bug")
        return path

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
        """Out-of-balance force of the free dofs at displacement x and pressure p (kPa);
        NaN where a cell is turned inside out."""
        if self.backend == "felupe":
            self._set(x)
            self.pressure.update(p)
            r = self._fem.tools.fun([self.solid, self.pressure], self.field)
            return np.asarray(r).ravel()[self.dof1]
        u = self._put(x)
        if not np.isfinite(self._c.evaluate(u, False)):
            return np.full(self.n, np.nan)
        self._c.cavity(u, False)
        return self._c.internal_force() - p * self._c.load_vector()

    def tangent(self, x: np.ndarray, p: float):
        """(dR/du, dR/dp, dV/du) at displacement x and pressure p."""
        if self.backend == "felupe":
            self._set(x)
            self.pressure.update(p)
            K = self._fem.tools.jac([self.solid, self.pressure], self.field).tocsr()
            self._c.cavity(self._put(x), False)
            g = self._c.load_vector()
            return K[self.dof1][:, self.dof1], -g, g
        u = self._put(x)
        self._c.evaluate(u, True)
        self._c.cavity(u, True)
        g = self._c.load_vector()
        return self._c.stiffness(p), -g, g

    def linearise(self, x: np.ndarray, p: float, shift=None, force=None):
        """The Newton system at (x, p) with ``force`` added to the residual and ``shift`` to
        the stiffness's diagonal (free dofs): condensed (cell centre nodes eliminated) for the
        compiled backend, whole for felupe's."""
        if self.backend == "compiled":
            return Condensed(self._c, self._put(x), p, shift, force,
                             ldl=self.linear_solver == "qdldl")
        return _Whole(self, x, p, shift, force)

    def volume(self, x: np.ndarray | None = None) -> float:
        """Cavity volume (mm^3): V = integral of pi r^2 dz along the deformed inner boundary,
        exact for the quadratic element edges."""
        return self._c.cavity(self._put(x), False)

    def _put(self, x):
        if x is not None:
            self.u.values.ravel()[self.dof1] = x
        return self.u.values

    def energy(self, x: np.ndarray) -> float:
        """Elastic energy stored in the shell at displacement x (mJ = kPa mm^3); NaN for Ogden
        (evaluated by felupe only)."""
        if self.material.model != "neo-hooke":
            return float("nan")
        return self._c.evaluate(self._put(x), False)

    def cavity_crossings(self, x: np.ndarray) -> int:
        """How often the deformed cavity surface crosses itself at displacement x: where a
        fold has pushed one part of it through another. The model has no self-contact, so
        such a state is one a real shell cannot take (S4.5's folds on deflation)."""
        u = self._put(x)
        return surface_crossings(self.rz[self.path_nodes] + u[self.path_nodes, ::-1])

    def apex_y(self) -> float:
        """Axial displacement of the cap's top on the axis (mm)."""
        return float(self.u.values[self.apex, 0])


class _Whole:
    """The Newton system without condensation (felupe backend): same interface as
    :class:`Condensed`."""

    sign_c = 1
    ldl = False  # factorised by LU only

    def __init__(self, model, x, p, shift, force):
        self.r = model.residual(x, p) + (0.0 if force is None else force)
        K, _, self.g = model.tangent(x, p)
        self.K = K if shift is None else K + sp.diags(shift)

    def full(self, du, with_residual=True):
        return du

    def row(self, c, r, with_residual=True):
        return c, r


def surface_crossings(pts: np.ndarray) -> int:
    """Proper crossings between non-adjacent segments of the polyline through ``pts``
    (n, 2): 0 for a simple curve."""
    a, d = pts[:-1], np.diff(pts, axis=0)
    n = len(a)
    i, j = np.triu_indices(n, 2)
    r, s, q = d[i], d[j], a[j] - a[i]
    den = r[:, 0] * s[:, 1] - r[:, 1] * s[:, 0]
    ok = np.abs(den) > 1e-300
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (q[:, 0] * s[:, 1] - q[:, 1] * s[:, 0]) / den
        w = (q[:, 0] * r[:, 1] - q[:, 1] * r[:, 0]) / den
    return int(np.count_nonzero(ok & (t > 0) & (t < 1) & (w > 0) & (w < 1)))


def _newton_step(L, c, r1: float, r2: float, residual: bool = True):
    """Solve [[K, -g, 0], [g, 0, -1], [c_u, c_p, c_v]] [du, dp, dv] = [-R, r1, r2] on the
    linearisation L (R = 0 with ``residual=False``); c has the layout [free dofs, p, V].
    Returns (du on the free dofs, dp, dv, stability): the full system's Newton step and a
    function giving the sign of its determinant (computed when asked: it costs a copy of U)."""
    cu, r2 = L.row(c[:-2], r2, residual)
    B = _Bordered(L, -L.g, L.g, np.concatenate((cu, c[-2:])))
    nb = L.g.size
    rhs = np.empty(nb + 2)
    if residual:
        np.negative(L.r, out=rhs[:nb])
    else:
        rhs[:nb] = 0.0
    rhs[nb], rhs[nb + 1] = r1, r2
    sol = B.solve(rhs)
    return L.full(sol[:nb], residual), sol[nb], sol[nb + 1], lambda: B.sign() * L.sign_c


class _LU:
    """Sparse LU of a stiffness matrix: symmetric mode (minimum degree on K + K^T, diagonal
    pivots), twice as fast as the general ordering here; the general one where it fails.
    Newton's convergence test is on the nonlinear residual, so a less accurate factor can
    only cost iterations, never a wrong equilibrium. ``sign``: the sign of det K."""

    def __init__(self, K):
        Kc = K.tocsc()
        try:
            self.lu = spla.splu(Kc, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                options={"SymmetricMode": True})
        except RuntimeError:
            self.lu = spla.splu(Kc)

    @property
    def sign(self) -> int:
        """Sign of det K (computed when asked: it costs a copy of U)."""
        lu = self.lu
        return int(np.prod(np.sign(lu.U.diagonal())) * parity(lu.perm_r) * parity(lu.perm_c))

    def solve(self, b):
        return self.lu.solve(b)


def _factor_solve(L, b):
    """(a factorisation of L.K with ``solve`` and ``sign``, L.K^-1 b): the linearisation's
    own LDL^T of the condensed stiffness (design/_axisym.py) where it has one and it solves
    to 1e-8 relative, else SuperLU's LU (raises RuntimeError where K is exactly singular)."""
    if L.ldl:
        try:
            f = L.factor()
            x = f.solve(b)
            if np.linalg.norm(L.matvec(x) - b) <= 1e-8 * np.linalg.norm(b):
                return f, x
        except RuntimeError:
            pass  # no pivoting: a zero or tiny pivot broke it down
    f = _LU(L.K)
    return f, f.solve(b)


class _Bordered:
    """Solver for [[K, fp, 0], [g, 0, -1], [c_u, c_p, c_v]] [du, dp, dv] = rhs, K = L.K.

    K is factorised once and the two border rows are eliminated (Keller's bordering
    algorithm), so one factorisation serves several right-hand sides. K alone is singular only
    exactly at a pressure extremum; there the full bordered matrix is factorised instead.

    The factorisation also gives the sign of det [[K, fp], [g, 0]] = det K (-g K^-1 fp), which
    is +1 where the stiffness at fixed volume is positive definite and changes wherever an
    eigenvalue of it crosses zero: at a turning point in volume or at a bifurcation.
    """

    def __init__(self, L, fp, g, c):
        n = self.n = fp.size
        self.fp, self.g, self.c = fp, g, c
        self.lu = self.full = None
        try:
            self.lu, self.a = _factor_solve(L, fp)
            ga, ca = g @ self.a, c[:n] @ self.a
            self._ga = ga
            # the 2 x 2 border system M [dp, dv] = r, solved by hand: [[m00, -1], [m10, m11]]
            self.M = (m00, m10, m11) = (-ga, c[n] - ca, c[n + 1])
            self.det = m00 * m11 + m10
            # |det| / |M|_F^2 bounds 1 / cond(M) within a factor of 2 (2 x 2)
            if not (np.all(np.isfinite(self.a))
                    and abs(self.det) > 1e-12 * (m00 * m00 + 1.0 + m10 * m10 + m11 * m11)):
                self.lu = None
        except RuntimeError:  # K exactly singular
            self.lu = None
        if self.lu is None:
            A = sp.bmat([[L.K, sp.csr_matrix(fp[:, None]), None],
                         [sp.csr_matrix(g[None, :]), None, sp.csr_matrix([[-1.0]])],
                         [sp.csr_matrix(c[None, :n]), sp.csr_matrix([[c[n]]]),
                          sp.csr_matrix([[c[n + 1]]])]], format="csc")
            self.full = spla.splu(A)

    def sign(self) -> int:
        """Sign of det [[K, fp], [g, 0]]: +1 where the volume-controlled state is stable."""
        if self.lu is None:
            return 0
        return int(self.lu.sign * np.sign(-self._ga))

    def solve(self, rhs):
        if self.full is not None:
            return self.full.solve(rhs)
        n = self.n
        b = self.lu.solve(rhs[:n])
        r0, r1 = rhs[n] - self.g @ b, rhs[n + 1] - self.c[:n] @ b
        m00, m10, m11 = self.M
        dp = (r0 * m11 + r1) / self.det
        dv = (m00 * r1 - m10 * r0) / self.det
        out = np.empty(n + 2)
        np.subtract(b, self.a * dp, out=out[:n])
        out[n], out[n + 1] = dp, dv
        return out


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
        self.sign = 0
        self.fixed = np.zeros(n + 2)  # third border row dv = 0: the volume is prescribed
        self.fixed[n + 1] = 1.0
        self.bifurcations: list = []  # (V, p, stability sign after) where the path branches
        self.stalled: list = []  # (V, p, error) of snaps that landed stalled (:meth:`_stalled`)

    def _err(self, R, c1):
        return max(float(np.abs(R).max()) / self.force, abs(c1) / self.ro3)

    def tangent(self, s: _State, direction: float) -> np.ndarray:
        """Unit tangent at s (weighted norm) whose volume component has the sign given."""
        du, dp, dv, stability = _newton_step(self.m.linearise(s.x, s.p), self.fixed, 0.0,
                                             direction, residual=False)
        self.sign = stability()
        t = np.r_[du, dp, dv]
        return t / np.linalg.norm(t * self.w)

    def segment(self, s: _State, tan: np.ndarray, stop, max_steps: int, record):
        """Follow the path from s along tan (from :meth:`tangent`) until stop(state, tangent)
        is true or the volume turns. Returns the state, its tangent and the event: None
        (stopped), "turn" (the state returned is the first past the turning point) or "stuck"
        (no step from the state returned converges, down to a step of 1e-7). Where the
        stability at fixed volume changes while the volume goes on (a bifurcation, which this
        path passes through on whichever branch the corrector finds) the state is noted in
        :attr:`bifurcations`."""
        m, n, w = self.m, self.n, self.w
        last = sign = self.sign
        ds = 0.5 * self.ds_max
        for _ in range(max_steps):
            self.steps += 1
            xs = np.r_[s.x, s.p, s.v]
            for _attempt in range(16):
                trial = xs + ds * tan
                xi, pi, vi = trial[:n].copy(), trial[n], trial[n + 1]
                cw = tan * w * w
                ok = False
                its = nfact = 0
                for its in range(1, 2 * self.max_iter + 1):
                    R = m.residual(xi, pi)
                    if not np.all(np.isfinite(R)):
                        break  # an element turned inside out: retry with a shorter step
                    c1 = m.volume(xi) - vi
                    c2 = (float(cw[:n] @ (xi - xs[:n])) + cw[n] * (pi - xs[n])
                          + cw[n + 1] * (vi - xs[n + 1]) - ds)
                    if max(self._err(R, c1), abs(c2)) < self.tol:
                        ok = True
                        break
                    # a full Newton step: measured faster here than chord steps on one
                    # factorisation, because quadratic convergence lets the steps grow
                    nfact += 1
                    try:
                        du, dp, dv, stability = _newton_step(m.linearise(xi, pi), cw, -c1,
                                                             -c2)
                    except (RuntimeError, np.linalg.LinAlgError):
                        break
                    if not (np.all(np.isfinite(du)) and math.isfinite(dp)):
                        break
                    xi += du
                    pi += dp
                    vi += dv
                self.newton += its
                if ok:
                    break
                ds *= 0.5
                if ds < 1e-7:
                    # no equilibrium continues the path from s (a cusp, or cells about to
                    # turn inside out): the caller lets the shell move on dynamically
                    return s, tan, "stuck"
            new = np.r_[xi, pi, vi] - xs
            new /= np.linalg.norm(new * w)
            if nfact:  # the last iterate's factorisation: within tolerance of the solution
                sign = stability()
            turned = np.sign(new[n + 1]) != np.sign(tan[n + 1])
            s = _State(xi, pi, vi)
            if turned:
                return s, new, "turn"
            if sign * last < 0:
                self.bifurcations.append((s.v, s.p, sign))
            last = sign or last
            record(s)
            tan = new
            if stop(s, tan):
                return s, tan, None
            ds = min(self.ds_max, ds * (1.6 if nfact <= 3 else (1.0 if nfact <= 5 else 0.5)))
        raise SolverError(f"segment not complete after {max_steps} steps "
                          f"(p/G = {s.p / self.G:.4f})")

    def snap(self, s: _State, dv: float, max_steps: int = 2000) -> _State:
        """The isochoric snap from the turning point s, simulated: the volume moves on by dv
        (a ramp over 20 time units) and the shell, given a small mass and damping, moves
        dynamically (Newmark, with numerical dissipation) until a static Newton solve from
        where it has got to converges to a stable equilibrium at that volume. The time step
        halves when a step fails (an element turning inside out, Newton not converging) and
        grows after a success."""
        m, n = self.m, self.n
        beta, gamma = 0.3025, 0.6  # Newmark with numerical damping of high frequencies
        # light: quasi-static until the fold lets go
        mass = 1e-3 * np.abs(m.tangent(s.x, s.p)[0].diagonal())
        damping = 0.1
        u, p = s.x.copy(), s.p
        vel = np.zeros(n)
        acc = np.zeros(n)
        t, dt, ramp = 0.0, 1.0, 20.0
        probe = 0.05 * m.g.ro_mm  # try to come to rest once this slow (mm per time step)
        failed = 0
        for _ in range(max_steps):
            vt = s.v + dv * min(1.0, (t + dt) / ramp)
            un, pn, ok = u.copy(), p, False
            for _it in range(10):
                a_new = (un - u - dt * vel) / (beta * dt * dt) - (0.5 - beta) / beta * acc
                v_new = vel + dt * ((1 - gamma) * acc + gamma * a_new)
                R = m.residual(un, pn)
                if not np.all(np.isfinite(R)):
                    break
                inertia = mass * (a_new + damping * v_new)
                c1 = m.volume() - vt
                if self._err(inertia + R, c1) < 100 * self.tol:  # the motion needs no more
                    ok = True
                    break
                self.newton += 1
                shift = mass * (1 / (beta * dt * dt) + damping * gamma / (beta * dt))
                try:
                    du, dp, _, _ = _newton_step(m.linearise(un, pn, shift, inertia),
                                                self.fixed, -c1, 0.0)
                except (RuntimeError, np.linalg.LinAlgError):
                    break
                un += du
                pn += dp
            if not ok:
                dt *= 0.5
                if dt < 1e-6:
                    raise SolverError(f"the snap from V/r_o^3 = {s.v / self.ro3:.4f} (absolute) "
                                      "failed: the time step fell below 1e-6")
                continue
            u, p, vel, acc, t = un, pn, v_new, a_new, t + dt
            dt = min(1.3 * dt, 200.0)
            creep = np.abs(vel).max() * dt
            if t > ramp and creep < probe:
                rest = self._rest(u, p, s.v + dv)
                if rest is not None:
                    return rest
                failed += 1
                if failed >= STALLED_RESTS:
                    rest = self._stalled(u, p, s.v + dv)
                    if rest is not None:
                        return rest
                probe = 0.3 * creep  # not yet: try again once it has slowed down more
        raise SolverError(f"the snap from V/r_o^3 = {s.v / self.ro3:.4f} (absolute) did not "
                          f"come to rest in {max_steps} time steps")

    def _stalled(self, u, p, vt) -> _State | None:
        """The state where a snap has stalled, if it is a stable equilibrium to the dynamic
        steps' tolerance (100 tol): beside a soft mode the damped motion stops within that
        tolerance while no static Newton step improves on it (the residual's curvature
        along the mode outweighs the step's gain: Table S5's D4, on deflation). Noted in
        :attr:`stalled`."""
        m = self.m
        R = m.residual(u, p)
        err = self._err(R, m.volume() - vt) if np.all(np.isfinite(R)) else math.inf
        if not err < 100 * self.tol:
            return None
        stability = _newton_step(m.linearise(u, p), self.fixed, 0.0, 0.0, residual=False)[3]
        if stability() <= 0:
            return None
        self.stalled.append((vt, p, err))
        return _State(u.copy(), p, vt)

    def _rest(self, u, p, vt) -> _State | None:
        """Static Newton at volume vt from (u, p): the equilibrium if it converges to a stable
        one (the sign of the last factorisation), else None."""
        m = self.m
        u = u.copy()
        stability = None
        for _it in range(self.max_iter):
            R = m.residual(u, p)
            if not np.all(np.isfinite(R)):
                return None
            c1 = m.volume() - vt
            if self._err(R, c1) < self.tol:
                return _State(u, p, vt) if stability is not None and stability() > 0 else None
            self.newton += 1
            try:
                du, dp, _, stability = _newton_step(m.linearise(u, p), self.fixed, -c1, 0.0)
            except (RuntimeError, np.linalg.LinAlgError):
                return None
            u += du
            p += dp
        return None


def initial_slope(model: ShellModel) -> float:
    """The PV curve's slope at its start, dp/dV at V = 0, as r_o^3/G dp/dV: from the tangent
    stiffness at the stress-free state, one linear solve (K du = g at p = 0, dV/dp = g.du).
    A measured curve's initial slope is G/r_o^3 times this, which is how a bench fits G
    (the paper's "initial slope of the PV curve", Fig. 2A)."""
    from scipy.sparse.linalg import spsolve

    x = np.zeros(model.n)
    K, _, g = model.tangent(x, 0.0)
    dv_dp = float(g @ spsolve(K.tocsc(), g))
    if not dv_dp > 0:
        raise SolverError(f"the stress-free tangent gives dV/dp = {dv_dp:g}: not a stable "
                          "start (a meshing bug)")
    return model.g.ro_mm ** 3 / (dv_dp * model.material.g_kpa)


def simulate(model: ShellModel, *, ds_volume: float = 0.05, tol: float = 1e-8,
             max_iter: int = 8, max_steps: int = 1500, until: str = "cycle",
             modes: tuple = (), keep_states: bool = False) -> Curve:
    """The volume-controlled cycle of S3.2 in the model.

    Each stroke is traced by pseudo-arclength continuation. Where the volume turns (an
    isochoric snap: ▶ on inflation, ◀ on deflation) the stroke leaves the branch the way the
    experiment does: the volume moves on by 0.02 r_o^3 while the shell, given a small mass and
    damping, moves dynamically until it rests on another branch (:meth:`_Tracer.snap`); the
    stroke goes on from there. Inflation goes on through every snap to 5 % past the volume
    where the everted branch is back at p_max (S4.5), at most 4 r_o^3 past the first snap
    (3 r_o^3 without one); deflation at zero added volume, where the pressure and volume left
    are the closure error. Bifurcations, where
    the stability at fixed volume changes without a turn (read off the sign of the factorised
    Jacobian), are passed through and listed in the notes. ``until="pmax"`` stops inflation
    at its first snap or once the pressure has fallen 5 % below its maximum (for studies of
    p_max alone). ``modes`` (e.g. (1, 2, 3, 4)) checks each stroke's equilibria against those
    non-axisymmetric Fourier modes (design/_fourier.py) and records in ``Curve.asym`` where
    each stroke first loses stability to one: where a 3D shell would leave the axisymmetric
    path (S4.1). It does not change the path. ``keep_states`` keeps the displacements of
    every recorded state in ``Curve.states`` (for :func:`design.figures.plot_shapes`).
    """
    if modes and model.material.model != "neo-hooke":
        raise GeometryError("the Fourier-mode check evaluates neo-Hooke only")
    t0 = time.perf_counter()
    T = _Tracer(model, ds_volume, tol, max_iter)
    ro3, G = T.ro3, T.G
    x = np.zeros(model.n)
    v0 = model.volume(x)
    rows = {"infl": [(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)], "defl": []}
    shapes = {"infl": [model._put(x).copy()], "defl": []} if keep_states else None
    notes: list = []

    strain = [0.0, None]  # the cycle's peak and where (stroke, V, p, reference z, r)

    def row(s, name):
        u = model._put(s.x)
        if shapes is not None:
            shapes[name].append(u.copy())
        eps, at = model._c.max_strain(u)
        if eps > strain[0]:
            strain[0], strain[1] = eps, (name, s.v - v0, s.p, float(at[0]), float(at[1]))
        return (s.p, s.v - v0, model.apex_y(), model.energy(s.x),
                float(model.cavity_crossings(s.x) > 0), eps)

    kept = {"infl": [], "defl": []}  # the equilibria, for the Fourier-mode check

    def rec(name):
        def record(s):
            rows[name].append(row(s, name))
            if modes:
                kept[name].append((s.x, s.p, s.v))
        return record

    peak = [0.0]
    snaps = {"infl": [], "defl": []}  # volumes (added) where each stroke's snaps started
    jumps = {"infl": [], "defl": []}  # the apex travel in each (mm)

    def stroke(s, direction, stop, name):
        """Trace a stroke from s, snapping at every turning point in volume, and snapping the
        same way where the path cannot be continued (at most three times a stroke)."""
        stuck = 0
        while True:
            tan = T.tangent(s, direction)
            s, tan, event = T.segment(s, tan, stop, max_steps, rec(name))
            if event is None:
                return s
            if event == "stuck":
                stuck += 1
                if stuck > 3:
                    raise SolverError(f"no convergence at V/r_o^3 = {(s.v - v0) / ro3:.4f}, "
                                      f"p/G = {s.p / G:.4f}, even after snapping past it")
                notes.append(f"the {name}ation path could not be continued at V/r_o^3 = "
                             f"{(s.v - v0) / ro3:.4f}, p/G = {s.p / G:.5f}: snapped from there")
            snaps[name].append(s.v - v0)
            y_before = model.apex_y()
            s = T.snap(s, direction * 0.02 * ro3)
            jumps[name].append(model.apex_y() - y_before)
            rows[name].append(row(s, name))
            if stop(s, None):
                return s

    def stop_inflation(st, t):
        if not snaps["infl"]:
            peak[0] = max(peak[0], st.p)
        if until == "pmax":
            return st.p < 0.95 * peak[0] or bool(snaps["infl"])
        if snaps["infl"]:
            # on through the folds to where the everted branch is back at p_max (where the
            # isobaric snap of a pressure-controlled inflation lands), then 5 % further in
            # volume, as S4.5 does: deflation then starts on the everted branch, and p_min is
            # its minimum (an earlier stop leaves deflation on the folds between the branches)
            if landing[0] is None and st.p >= peak[0]:
                landing[0] = st.v
            return ((landing[0] is not None and st.v >= v0 + 1.05 * (landing[0] - v0))
                    or st.v >= v0 + snaps["infl"][0] + 4 * ro3)
        return st.v >= v0 + 3.0 * ro3

    landing = [None]
    s = stroke(_State(x, 0.0, v0), +1.0, stop_inflation, "infl")
    closure = float("nan")
    if until == "cycle" and not snaps["infl"]:
        # no instability: volume-controlled deflation retraces the same equilibria
        notes.append("no turning point in volume up to 3 r_o^3: no isochoric snap; "
                     "deflation retraces inflation")
        rows["defl"] = rows["infl"][::-1]
        if shapes is not None:
            shapes["defl"] = shapes["infl"][::-1]
        closure = 0.0
    elif until == "cycle":
        rows["defl"].append(rows["infl"][-1])
        if shapes is not None:
            shapes["defl"].append(shapes["infl"][-1])
        s = stroke(s, -1.0, lambda st, t: st.v <= v0, "defl")
        d = rows["defl"]
        if len(d) >= 2 and d[-1][1] < 0 <= d[-2][1]:  # the last step overshot V = 0 a little
            a, b = d[-2], d[-1]
            f = a[1] / (a[1] - b[1])
            d[-1] = tuple(a[k] + f * (b[k] - a[k]) for k in range(4)) + (a[4], a[5])
        closure = max(abs(d[-1][0]) / G, abs(d[-1][1]) / ro3)
    for v, p, err in T.stalled:
        notes.append(f"a snap stalled beside a soft mode and landed at V/r_o^3 = "
                     f"{(v - v0) / ro3:.4f}, p/G = {p / G:.5f}, an equilibrium to {err:.1e} "
                     f"(not {tol:g}: no Newton step improves on it)")
    for v, p, sign in T.bifurcations:
        notes.append(f"the path {'loses' if sign < 0 else 'regains'} stability at fixed volume "
                     f"at V/r_o^3 = {(v - v0) / ro3:.4f}, p/G = {p / G:.5f} (a bifurcation)")
    asym = {}
    for name, states in kept.items():
        hit = first_loss(model, [(x, p) for x, p, _ in states], modes) if states else None
        if hit is not None:
            k, f, n = hit
            (_, pa, va), (_, pb, vb) = states[k], states[min(k + 1, len(states) - 1)]
            asym[name] = (n, va + f * (vb - va) - v0, pa + f * (pb - pa))
    v_snap_up = snaps["infl"][0] if snaps["infl"] and until == "cycle" else None
    v_snap_down = snaps["defl"][-1] if snaps["defl"] else None  # the return to inflation: ◀
    out = {}
    for name, r in rows.items():
        arr = np.array(r, dtype=float).reshape(-1, 6)
        out[name] = {"p": arr[:, 0], "v": arr[:, 1], "y": arr[:, 2], "u": arr[:, 3],
                     "fold": arr[:, 4], "strain": arr[:, 5]}
    if not np.all(np.isfinite(out["infl"]["u"])):
        # no energy evaluation (Ogden): the pressure's work, equal to it on quasi-static paths
        u0 = 0.0
        for name in ("infl", "defl"):
            d = out[name]
            p, v = d["p"], d["v"]
            d["u"] = u0 + np.r_[0.0, np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(v))][:p.size]
            u0 = d["u"][-1] if p.size else u0
    return Curve(model.g, model.material, out["infl"], out["defl"], v0, v_snap_up, v_snap_down,
                 closure, time.perf_counter() - t0, T.steps, T.newton, notes,
                 jumps["infl"][0] if jumps["infl"] else None, asym, tuple(modes), strain[0],
                 shapes, strain[1], {k: list(v) for k, v in snaps.items()})


def _extremum(v, p, kind, floor):
    """First local maximum (kind=+1) or minimum (-1) of p along a traced stroke that stands
    out by ``floor`` from the stroke's start, refined by the parabola through it and its
    neighbours: (index, v, p), or None. The traced path is an equilibrium to 1e-8, so any
    extremum is a real one; the floor only skips the start of a stroke."""
    q = kind * np.asarray(p)
    for i in _peaks(q):
        if q[i] - q[0] > floor:
            return _refined(v, q, i, kind)
    return None


def _lowest_minimum(v, p, v_end):
    """The lowest local minimum of p along a deflation stroke before it reaches volume
    ``v_end`` (where its snap back to the inflation branch starts; None: the whole stroke),
    refined like :func:`_extremum`: (index, v, p), or None."""
    q = -np.asarray(p)
    found = [_refined(v, q, i, -1) for i in _peaks(q) if v_end is None or v[i] > v_end]
    return min(found, key=lambda r: r[2]) if found else None


def _peaks(q):
    """Indices of the interior local maxima of q (the first of a flat top)."""
    return [i for i in range(1, q.size - 1) if q[i] >= q[i - 1] and q[i] > q[i + 1]]


def _refined(v, q, i, kind):
    """(i, v, p) of the peak of the parabola through rows i - 1, i, i + 1 (q = kind * p)."""
    x0, x1, x2 = v[i - 1], v[i], v[i + 1]
    y0, y1, y2 = q[i - 1], q[i], q[i + 1]
    den = (x0 - x1) * (x0 - x2) * (x1 - x2)
    A = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / den
    B = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / den
    if A < 0:
        xa = min(max(-B / (2 * A), min(x0, x2)), max(x0, x2))
        return i, xa, kind * _parabola(x0, x1, x2, y0, y1, y2, xa)
    return i, x1, kind * y1


def _parabola(x0, x1, x2, y0, y1, y2, x):
    """Lagrange parabola through three points, at x."""
    return (y0 * (x - x1) * (x - x2) / ((x0 - x1) * (x0 - x2))
            + y1 * (x - x0) * (x - x2) / ((x1 - x0) * (x1 - x2))
            + y2 * (x - x0) * (x - x1) / ((x2 - x0) * (x2 - x1)))


def _crossing(v, p, level, start):
    """Linear interpolation weight where p first reaches ``level`` from below after index
    ``start``: (i, f) with the crossing between rows i and i + 1, or None."""
    for i in range(start, len(p) - 1):
        if p[i] < level <= p[i + 1]:
            return i, (level - p[i]) / (p[i + 1] - p[i])
    return None


# the admissible path's strain bound: Dragon Skin 30 breaks at 364 % elongation (Smooth-On's
# data sheet), ln(4.64) = 1.53; a state strained beyond it cannot be on a real actuator's path
STRAIN_LIMIT = 1.53


def admissible(c: Curve, name: str) -> dict:
    """Where stroke ``name`` ("infl", "defl") stops being admissible, and its threshold there.

    The rule (issue #9, part 1; docs/shell-model.md): a state is admissible while its cavity
    surface does not cross itself, its largest principal log strain stays within
    ``STRAIN_LIMIT``, and (with ``Curve.modes``) it is stable against the Fourier modes
    checked. A stroke leaves its first branch at the first fold (the first turning point in
    volume, where its first snap started) or at the first inadmissible state, whichever comes
    first; under pressure control it leaves at the first pressure extremum (maximum on
    inflation, minimum on deflation) before that. Returns ``p`` (kPa: that extremum, or the
    pressure where the branch is left), ``v`` (mm^3 added), ``end`` (what ended the window:
    "extremum", "fold", "self-contact", "strain", "mode n=N", "end of stroke") and
    ``where``: what ended the branch after the extremum, if anything. None values without the
    curve's strain column (a cached curve of an older model)."""
    d = c.infl if name == "infl" else c.defl
    out = {"p": None, "v": None, "end": None, "where": None}
    if "strain" not in d or d["p"].size < 3:
        return out
    v, p = d["v"], d["p"]
    sign = 1.0 if name == "infl" else -1.0
    ro3 = c.geometry.ro_mm ** 3
    ends = []  # (row index where the state is no longer on the admissible branch, why)
    snaps = c.snaps.get(name) or []
    if snaps:
        past = np.flatnonzero(sign * (v - snaps[0]) > 1e-9 * ro3)  # the row after the snap
        if past.size:
            ends.append((int(past[0]), "fold"))
    for why, bad in (("self-contact", d["fold"] > 0.5), ("strain", d["strain"] > STRAIN_LIMIT)):
        k = np.flatnonzero(bad)
        if k.size:
            ends.append((int(k[0]), why))
    if name in c.asym:
        n, va, _ = c.asym[name]
        k = np.flatnonzero(sign * (v - va) >= 0)
        if k.size:
            ends.append((int(k[0]), f"mode n={n}"))
    e, why = min(ends) if ends else (v.size - 1, "end of stroke")
    window = p[:max(e, 1) + 1] if why == "end of stroke" else p[:max(e, 1)]
    q = sign * window
    floor = 1e-4 * c.material.g_kpa
    for i in _peaks(q):
        if q[i] - q[0] > floor:
            _, vx, px = _refined(v, q, i, int(sign))
            out.update(p=float(px), v=float(vx), end="extremum", where=why)
            return out
    k = window.size - 1
    out.update(p=float(window[k]), v=float(v[k]), end=why)
    return out


def thresholds(c: Curve) -> dict:
    """Normalised thresholds of a simulated cycle (None where the curve lacks them).

    Isobaric (S5.1, under pressure control): p_max is the first pressure maximum on
    inflation; p_min is the lowest pressure minimum of deflation before its snap back to the
    inflation branch (◀): a pressure-controlled deflation snaps at each fold of the everted
    branch and keeps an extended state down to there. Their snaps (ΔV, Δy, released energy ΔU =
    p ΔV - change of internal energy) run from there to where the other branch first reaches
    the same pressure: the everted branch after the isochoric snap for p_max, the inflation
    branch for p_min. Isochoric: the turning points in volume where the simulated snaps
    started. With ``Curve.modes`` (simulate(modes=...)): n_asym_infl, v_asym_infl_over_ro3,
    p_asym_infl_over_g (and _defl), where each stroke first loses stability to a Fourier
    mode n >= 1 (None: it stays stable), and p_buckle_over_pmax: the share of the
    axisymmetric p_max a 3D shell is sure to reach, p_asym_infl / p_max if that loss comes
    first, else 1. Load sensitivity (eq. 8, S6): dp/dF_y = dy/dV at p_max and at p_min, given
    as r_o^2 dp/dF_y. The stroke of the isochoric snap itself is ``dy_snap_over_ro``; S8's
    stroke, the apex travel from the state at p_max to the state at p_min, is
    ``dy_states_over_ro``. ``p_min_folded``: whether the cavity surface crosses itself in the
    state at p_min (a fold a real shell's self-contact would stop: the model has none), and
    ``fold_share_defl`` the share of deflation states where it does.
    """
    G, ro = c.material.g_kpa, c.geometry.ro_mm
    ro3 = ro ** 3
    keys = ("p_max_over_g", "p_min_over_g", "v_max_over_ro3", "v_min_over_ro3",
            "stroke_pmax_over_ro", "v_pmax_over_ro3", "dy_snap_over_ro", "dv_pmax_over_ro3",
            "du_pmax_over_g_ro3", "v_pmin_over_ro3", "dv_pmin_over_ro3", "dy_pmin_over_ro",
            "du_pmin_over_g_ro3", "dpdf_pmax_ro2", "dpdf_pmin_ro2", "dy_states_over_ro",
            "strain_max", "p_min_folded", "fold_share_defl", "p_max_rule_over_g",
            "p_min_rule_over_g", "v_pmax_rule_over_ro3", "v_pmin_rule_over_ro3",
            "rule_infl", "rule_defl", "strain_max_stroke", "strain_max_v_over_ro3",
            "strain_max_z_over_ro", "strain_max_r_over_ro")
    if c.modes:
        keys += tuple(f"{q}_asym_{name}{unit}" for name in ("infl", "defl")
                      for q, unit in (("n", ""), ("v", "_over_ro3"), ("p", "_over_g")))
        keys += ("p_buckle_over_pmax",)
    out = dict.fromkeys(keys)
    fi, fd = c.infl, c.defl
    floor = 1e-4 * G

    def interp(arr, i, f):
        return float(arr[i] + f * (arr[i + 1] - arr[i]))

    def slope(d, i):
        j0, j1 = max(i - 1, 0), min(i + 1, len(d["v"]) - 1)
        return float((d["y"][j1] - d["y"][j0]) / (d["v"][j1] - d["v"][j0]))

    y_pmax = None
    up = _extremum(fi["v"], fi["p"], +1, floor)
    if up is not None:
        i, vx, px = up
        out["p_max_over_g"], out["v_pmax_over_ro3"] = px / G, vx / ro3
        out["dpdf_pmax_ro2"] = slope(fi, i) * ro ** 2
        y_pmax = float(np.interp(vx, fi["v"][:i + 2], fi["y"][:i + 2]))
        # the branch that regains p_max: past the isochoric snap, or the same one further on
        after = i + 1
        if c.v_snap_infl is not None:
            after = int(np.argmax(fi["v"] > c.v_snap_infl + 1e-9 * ro3))
        if after > i:
            hit = _crossing(fi["v"], fi["p"], px, after)
            if hit is not None:
                j, f = hit
                yx, ux = (float(np.interp(vx, fi["v"][:i + 2], fi[k][:i + 2])) for k in "yu")
                dv = interp(fi["v"], j, f) - vx
                out["dv_pmax_over_ro3"] = dv / ro3
                out["stroke_pmax_over_ro"] = (interp(fi["y"], j, f) - yx) / ro
                out["du_pmax_over_g_ro3"] = (px * dv - (interp(fi["u"], j, f) - ux)) / (G * ro3)
    down = _lowest_minimum(fd["v"], fd["p"], c.v_snap_defl) if fd["p"].size > 2 else None
    if down is not None:
        i, vx, px = down
        out["p_min_over_g"], out["v_pmin_over_ro3"] = px / G, vx / ro3
        out["dpdf_pmin_ro2"] = slope(fd, i) * ro ** 2
        if "fold" in fd:
            out["p_min_folded"] = bool(fd["fold"][i])
        if y_pmax is not None:  # S8: the apex's travel between the two thresholds' states
            y_pmin = float(np.interp(-vx, -fd["v"][:i + 2], fd["y"][:i + 2]))
            out["dy_states_over_ro"] = (y_pmin - y_pmax) / ro
        hit = _crossing(fi["v"], fi["p"], px, 0)  # the inflation branch, rising from p = 0
        if hit is not None and px > 0:
            j, f = hit
            yx = float(np.interp(-vx, -fd["v"][:i + 2], fd["y"][:i + 2]))
            ux = float(np.interp(-vx, -fd["v"][:i + 2], fd["u"][:i + 2]))
            dv = vx - interp(fi["v"], j, f)
            out["dv_pmin_over_ro3"] = dv / ro3
            out["dy_pmin_over_ro"] = (yx - interp(fi["y"], j, f)) / ro
            # deflation releases: the internal energy given up beyond the fluid's work p dV
            out["du_pmin_over_g_ro3"] = ((ux - interp(fi["u"], j, f)) - px * dv) / (G * ro3)
    if c.v_snap_infl is not None:
        out["v_max_over_ro3"] = c.v_snap_infl / ro3
    if c.dy_snap is not None:
        out["dy_snap_over_ro"] = c.dy_snap / ro
    if c.v_snap_defl is not None:
        out["v_min_over_ro3"] = c.v_snap_defl / ro3
    out["strain_max"] = c.strain_max
    if c.strain_at is not None:
        stroke, v_at, _, z_at, r_at = c.strain_at
        out["strain_max_stroke"] = stroke
        out["strain_max_v_over_ro3"] = v_at / ro3
        out["strain_max_z_over_ro"], out["strain_max_r_over_ro"] = z_at / ro, r_at / ro
    for name, key in (("infl", "max"), ("defl", "min")):
        a = admissible(c, name)
        if a["p"] is not None:
            out[f"p_{key}_rule_over_g"] = a["p"] / G
            out[f"v_p{key}_rule_over_ro3"] = a["v"] / ro3
            out[f"rule_{name}"] = a["end"] if a["where"] is None else f"{a['end']}, then {a['where']}"
    if "fold" in fd and fd["fold"].size:
        out["fold_share_defl"] = float(np.mean(fd["fold"]))
    for name, (n, v, p) in c.asym.items():
        out[f"n_asym_{name}"] = n
        out[f"v_asym_{name}_over_ro3"] = v / ro3
        out[f"p_asym_{name}_over_g"] = p / G
    if c.modes and out["p_max_over_g"] is not None:
        first = c.asym.get("infl")
        before = first is not None and first[1] / ro3 < out["v_pmax_over_ro3"]
        out["p_buckle_over_pmax"] = first[2] / G / out["p_max_over_g"] if before else 1.0
    return out
