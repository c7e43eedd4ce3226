"""An independent 3D check of the shell model (issue #9, part 3): felupe's own 3D continuum.

The cross-section of :func:`.geometry.mesh` is revolved into triquadratic hexahedra (felupe's
``hexahedron27``, the 3D counterpart of the axisymmetric model's Q9 cells), over half the
circle: the cap shift of S4.2 (eq. 2, along x) leaves the plane y = 0 a plane of symmetry,
and the half model with u_y = 0 on it holds the deformations symmetric about that plane
(the tilt the shift starts among them; modes antisymmetric about it need the full circle).
The solid is felupe's ``SolidBodyNearlyIncompressible`` (neo-Hooke, cell-wise mean
dilatation, the axisymmetric model's formulation); the cavity volume is integrated over the
revolved cavity faces, and the pressure is its Lagrange multiplier (volume control, as in
:mod:`.model`). Nothing here is shared with :mod:`._axisym` or :mod:`._coupled` except the
cross-section mesh, so the two can be compared.

Units: mm, kPa, mm^3. Volumes and loads refer to the whole actuator (twice the half model's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .geometry import DEFAULT_ASPECT, Geometry, mesh
from .model import Material, ShellModel, SolverError

# 1D quadratic Lagrange polynomials on nodes -1, 0, 1, their derivatives, 3-point Gauss rule
_GX = np.array([-math.sqrt(0.6), 0.0, math.sqrt(0.6)])
_GW = np.array([5.0, 8.0, 5.0]) / 9.0


def _lagrange(x):
    return np.array([x * (x - 1) / 2, 1 - x * x, x * (x + 1) / 2])


def _dlagrange(x):
    return np.array([x - 0.5, -2 * x, x + 0.5])


def _face_tensor() -> np.ndarray:
    """S[a, b, c] with the volume of a biquadratic face V_f = -sum S z_a x_b y_c: the
    integral of z (dx/dxi x dx/deta)_z over the face, nodes a = 3 i + j (i along xi, j along
    eta), antisymmetric in b, c."""
    T = np.zeros((9, 9, 9))
    for qi, wi in zip(_GX, _GW):
        for qj, wj in zip(_GX, _GW):
            L, dL = _lagrange(qi), _dlagrange(qi)
            M, dM = _lagrange(qj), _dlagrange(qj)
            h = np.outer(L, M).ravel()
            h1 = np.outer(dL, M).ravel()
            h2 = np.outer(L, dM).ravel()
            T += wi * wj * np.einsum("a,b,c->abc", h, h1, h2)
    return T - T.transpose(0, 2, 1)


class Solid3D:
    """Half of the actuator in 3D: ``n_phi`` hexahedra around the half circle, the
    cross-section meshed as the axisymmetric model's (``n_thick``, ``aspect``); ``eps_s``: the
    cap shift of S4.2 over r_o (0: none, the perfect shell)."""

    def __init__(self, g: Geometry, material: Material = Material(), *, n_thick: int = 4,
                 aspect: float = DEFAULT_ASPECT, n_phi: int = 12, eps_s: float = 1e-3):
        import felupe as fem

        if material.model != "neo-hooke":
            raise SolverError("the 3D check evaluates neo-Hooke only")
        self.g, self.material, self.n_phi = g, material, n_phi
        m = mesh(g, n_thick=n_thick, aspect=aspect)
        # the cross-section in (r, z), expanded along a third coordinate phi in [0, pi] and
        # made triquadratic there, then mapped onto the circle: every node lands exactly on
        # its circle (converting the revolved hexahedra would put mid-nodes on chords)
        flat = fem.Mesh(m.points.copy(), m.cells.copy(), "quad").expand(n=n_phi + 1, z=math.pi)
        flat = fem.mesh.convert(flat, order=2, calc_midfaces=True, calc_midvolumes=True)
        r, z, phi = flat.points.T
        # (r, z, phi) -> (r cos phi, -r sin phi, z) keeps the cells' orientation positive
        X = np.c_[r * np.cos(phi), -r * np.sin(phi), z]
        tol = 1e-9 * g.ro_mm
        key = np.round(X / (1e-6 * g.ro_mm)).astype(np.int64)
        _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
        inv = inv.ravel()
        self.X = X[first]
        self.cells = inv[flat.cells]
        self.rz = np.c_[r[first], z[first]]  # reference radius and height of each node
        self.phi = phi[first]
        # the cap shift of S4.2, eq. 2: uniform in the cap, tapering over the cone
        ri, ro = g.ri_mm, g.ro_mm
        rho = np.clip((self.rz[:, 0] - ri) / (ro - ri), 0.0, 1.0)
        self._shape = np.where(self.rz[:, 0] <= ri, 1.0,
                               np.where(rho < 1, (1 + np.cos(np.pi * rho)) / 2, 0.0))
        self._fem = fem
        self.set_imperfection(eps_s)

        # the axisymmetric model on the same cross-section: its Q9 nodes are the 3D nodes'
        # (r, z), and its cavity chain gives the cavity faces
        self.axi = ShellModel(g, material, n_thick=n_thick, aspect=aspect)
        from scipy.spatial import cKDTree

        d, self.node2d = cKDTree(self.axi.rz).query(self.rz)
        if d.max() > 1e-6 * g.ro_mm:
            raise SolverError("the 3D nodes do not sit on the cross-section's nodes: a meshing bug")
        on_axis = self.rz[:, 0] < tol
        table = -np.ones((len(self.axi.rz), 2 * n_phi + 1), np.int64)
        old = np.arange(len(flat.points))
        _, k2 = cKDTree(self.axi.rz).query(np.c_[r, z])
        st_old = np.rint(phi / (math.pi / (2 * n_phi))).astype(int)
        table[k2, st_old] = inv[old]
        path = self.axi.path_nodes  # wall base ... axis, each edge's midpoint between its ends
        faces = []
        for e in range(0, len(path) - 2, 2):
            a, mid, b = path[e], path[e + 1], path[e + 2]
            for j in range(0, 2 * n_phi, 2):
                faces.append([table[n, j + s] for n in (a, mid, b) for s in range(3)])
        self.faces = np.array(faces, dtype=np.int64)
        if (self.faces < 0).any():
            raise SolverError("a cavity face node is missing: a meshing bug")
        self._S = _face_tensor()
        # orientation: the same signed volume as the axisymmetric model's (it is negative
        # where a deep cone reaches below the base plane)
        self._sign = 1.0
        v, v_axi = 2 * self._volume_half(self.X), self.axi.volume(np.zeros(self.axi.n))
        self._sign = 1.0 if v * v_axi > 0 else -1.0
        self.v0 = self._sign * v

        base = (np.abs(self.rz[:, 1]) < tol) & (self.rz[:, 0] > g.ro_mm - tol)
        plane = (np.abs(self.X[:, 1]) < tol) | on_axis
        bounds = {"base": fem.Boundary(self.u, mask=base),
                  "plane": fem.Boundary(self.u, mask=plane, skip=(1, 0, 1))}
        self.dof0, self.dof1 = fem.dof.partition(self.field, bounds)
        self.n = self.dof1.size
        top = on_axis & (np.abs(self.rz[:, 1] - m.landmarks["zct"]) < tol)
        self.apex = int(np.flatnonzero(top)[0])  # the cap's top on the axis

    def set_imperfection(self, eps_s: float) -> None:
        """Make the stress-free geometry the revolved cross-section with the cap shifted by
        eps_s r_o along x (S4.2, eq. 2). Displacements are measured from it, so a state
        traced with one imperfection is carried to another by keeping the deformed positions
        (:func:`impose`); the imperfection changes volumes by about its gradient (2e-3 at
        eps_s = 1e-3), hence the ramp there."""
        fem = self._fem
        self.eps_s = eps_s
        self.delta = np.zeros_like(self.X)
        self.delta[:, 0] = eps_s * self.g.ro_mm * self._shape
        fm = fem.Mesh(self.Xs.copy(), self.cells.copy(), "hexahedron27")
        region = fem.RegionTriQuadraticHexahedron(fm)
        if not np.all(region.dV > 0):
            raise SolverError("the revolved mesh has cells turned inside out: a meshing bug")
        self.u = fem.Field(region, dim=3)
        self.field = fem.FieldContainer([self.u])
        m = self.material
        self.solid = fem.SolidBodyNearlyIncompressible(fem.NeoHooke(mu=m.g_kpa), self.field,
                                                       bulk=m.bulk_ratio * m.g_kpa)

    # --- the cavity --------------------------------------------------------------------
    def _volume_half(self, x):
        xf = x[self.faces]  # (nf, 9, 3)
        return -self._sign * np.einsum("abc,fa,fb,fc->", self._S, xf[..., 2], xf[..., 0],
                                       xf[..., 1])

    def volume(self, U: np.ndarray) -> float:
        """Cavity volume of the whole actuator (mm^3) at nodal displacements U (nnode, 3)."""
        return 2 * self._volume_half(self.Xs + U)

    @property
    def Xs(self):
        """The stress-free geometry: the revolved cross-section with the imperfection."""
        return self.X + self.delta

    def _volume_derivatives(self, x, hessian=True):
        """Gradient (nnode * 3) and Hessian (sparse; None without ``hessian``) of the whole
        actuator's cavity volume with respect to the nodal positions x."""
        S, s = self._S, -2 * self._sign
        xf = x[self.faces]
        X_, Y_, Z_ = xf[..., 0], xf[..., 1], xf[..., 2]
        gz = s * np.einsum("abc,fb,fc->fa", S, X_, Y_)
        gx = s * np.einsum("abc,fa,fc->fb", S, Z_, Y_)
        gy = s * np.einsum("abc,fa,fb->fc", S, Z_, X_)
        n = len(x)
        g = np.zeros((n, 3))
        for comp, gc in ((0, gx), (1, gy), (2, gz)):
            np.add.at(g[:, comp], self.faces, gc)
        if not hessian:
            return g.ravel(), None
        hzx = s * np.einsum("abc,fc->fab", S, Y_)  # d2/dz_a dx_b
        hzy = s * np.einsum("abc,fb->fac", S, X_)  # d2/dz_a dy_c
        hxy = s * np.einsum("abc,fa->fbc", S, Z_)  # d2/dx_b dy_c
        nf = len(self.faces)
        rows, cols, vals = [], [], []
        for (ci, cj, h) in ((2, 0, hzx), (2, 1, hzy), (0, 1, hxy)):
            I = 3 * self.faces[:, :, None] + ci
            J = 3 * self.faces[:, None, :] + cj
            I, J = np.broadcast_to(I, (nf, 9, 9)), np.broadcast_to(J, (nf, 9, 9))
            rows += [I.ravel(), J.ravel()]
            cols += [J.ravel(), I.ravel()]
            vals += [h.ravel(), h.ravel()]
        H = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(3 * n, 3 * n)).tocsr()
        return g.ravel(), H

    # --- the solid ---------------------------------------------------------------------
    def _set(self, U):
        self.u.values[:] = U
        # reset the mixed formulation's linearisation point to this state (see model._set)
        st = self.solid.results.state
        st.u[:] = self.u.values
        st.F = self.field.extract()

    def equations(self, U, p, with_tangent=True):
        """(residual of the free dofs, gradient of V on them, [tangent K - p H]) at nodal
        displacements U and pressure p (whole actuator: the half model's forces doubled)."""
        fem = self._fem
        self._set(U)
        r = 2 * np.asarray(fem.tools.fun([self.solid], self.field)).ravel()
        g, H = self._volume_derivatives(self.Xs + U, hessian=with_tangent)
        R = (r - p * g)[self.dof1]
        if not with_tangent:
            return R, g[self.dof1]
        K = 2 * fem.tools.jac([self.solid], self.field).tocsr()
        A = (K - p * H)[self.dof1][:, self.dof1]
        return R, g[self.dof1], A

    # --- states --------------------------------------------------------------------------
    def from_axisymmetric(self, u_axi: np.ndarray) -> np.ndarray:
        """Nodal displacements (nnode, 3): the revolved axisymmetric displacements ``u_axi``
        ((nnode_2d, 2) as (z, r), mm, as ``Curve.states`` holds them) applied to the
        imperfect geometry. (Putting the imperfect shell exactly where the perfect one is
        would undo the imperfection, which is not volume preserving: stresses of the order of
        the bulk modulus times its gradient, 10 G at eps_s = 1e-3.)"""
        uz, ur = u_axi[self.node2d, 0], u_axi[self.node2d, 1]
        c, s = np.cos(self.phi), -np.sin(self.phi)
        return np.c_[ur * c, ur * s, uz]

    def from_harmonics(self, C, y: np.ndarray) -> np.ndarray:
        """Nodal displacements (nnode, 3) of the coupled model ``C``'s state y
        (:class:`._coupled.CoupledModel` on :attr:`axi`): its harmonics evaluated at every
        node's angle."""
        H = C.expand(y)  # (harmonic, node, (z, r, phi))
        n2, ph = self.node2d, self.phi
        out = np.zeros((len(self.X), 3))
        for ih, k in enumerate(C.harmonics):
            c, s = np.cos(k * ph), np.sin(k * ph)
            uz, ur, uf = H[ih, n2, 0] * c, H[ih, n2, 1] * c, H[ih, n2, 2] * s
            # this mesh's angle runs from +x towards -y: e_r, e_phi accordingly
            out[:, 0] += ur * np.cos(ph) - uf * np.sin(ph)
            out[:, 1] += -ur * np.sin(ph) - uf * np.cos(ph)
            out[:, 2] += uz
        return out

    def asymmetry(self, U: np.ndarray) -> float:
        """Largest departure from axisymmetry of the displacements U (mm, from the imperfect
        geometry, so the imperfection itself does not count): over the rings of nodes that
        share a cross-section node, the largest spread (max - min) around the ring of the
        cylindrical components (r, phi, z). The discretisation leaves a ripple with the
        cells' period even on the perfect shell (1.7e-5 r_o at 8 cells around)."""
        c, s = np.cos(self.phi), -np.sin(self.phi)
        comp = np.c_[U[:, 0] * c + U[:, 1] * s, -U[:, 0] * s + U[:, 1] * c, U[:, 2]]
        comp[self.rz[:, 0] < 1e-9 * self.g.ro_mm, :2] = 0.0  # the axis: no direction
        hi = np.full((len(self.axi.rz), 3), -np.inf)
        lo = np.full((len(self.axi.rz), 3), np.inf)
        np.maximum.at(hi, self.node2d, comp)
        np.minimum.at(lo, self.node2d, comp)
        return float((hi - lo).max())


def against_coupled(S: Solid3D, C, x: np.ndarray, w: np.ndarray, p: float) -> tuple:
    """The coupled model ``C`` (on ``S.axi``) at its state x against this 3D model on the
    same displacement field, along the direction w (both in C's dofs) at pressure p:
    relative differences (3D / coupled - 1) of the generalised force R . w, of the pressure
    load (dV/du) . w, and of the cavity volume."""
    U, dU = S.from_harmonics(C, x), S.from_harmonics(C, w)
    R3, g3 = S.equations(U, p, with_tangent=False)
    f3, v3 = np.zeros(U.size), np.zeros(U.size)
    f3[S.dof1], v3[S.dof1] = R3, g3
    _, _, gc = C.tangent(x, p)
    return (f3 @ dU.ravel() / (C.residual(x, p) @ w) - 1, v3 @ dU.ravel() / (gc @ w) - 1,
            S.volume(U) / C.volume(x) - 1)


@dataclass
class Trace3D:
    """A volume-controlled stroke of the 3D model."""

    v: np.ndarray  # added volume (from the stress-free cavity), mm^3
    p: np.ndarray  # kPa
    asym: np.ndarray  # Solid3D.asymmetry, mm
    apex_x: np.ndarray  # lateral displacement of the cap's top on the axis, mm
    newton: int
    seconds: float
    end: str  # "past minimum" / "past maximum", "volume end", "stuck at ...", "steps"


def equilibrium(S: Solid3D, x: np.ndarray, p: float, vt: float, *, tol: float = 1e-7,
                max_iter: int = 12):
    """Newton's method on the volume-controlled equations from dofs x (nnode * 3) and
    pressure p (kPa) at cavity volume vt (mm^3): (x, p, iterations) at equilibrium (largest
    residual force below ``tol`` G r_o^2, volume within 1e-10 r_o^3), or None. A step that
    turns a cell inside out or more than doubles the residual is halved (at most 6 times).
    The default ``tol`` is about 1 % of a nodal pressure force at p = 0.004 G on the
    4-across mesh: pass a smaller one where the pressure or a load is that small (the
    residual's floor is a few 1e-13 G r_o^2)."""
    G, ro = S.material.g_kpa, S.g.ro_mm
    free = S.dof1

    def state(x, p):
        Uc = x.reshape(-1, 3)
        R, g, A = S.equations(Uc, p)
        return R, g, A, S.volume(Uc) - vt

    R, g, A, ev = state(x, p)
    for it in range(max_iter + 1):
        if not np.all(np.isfinite(R)):
            return None
        if np.abs(R).max() < tol * G * ro ** 2 and abs(ev) < 1e-10 * ro ** 3:
            return x, p, it
        if it == max_iter:
            return None
        B = sp.bmat([[A, -g[:, None]], [-g[None, :], None]]).tocsc()
        try:
            d = spla.splu(B, permc_spec="COLAMD").solve(np.r_[-R, ev])
        except RuntimeError:  # singular
            return None
        size = np.linalg.norm(np.r_[R, ev / ro])
        f = 1.0
        for _ in range(7):
            x1 = x.copy()
            x1[free] += f * d[:-1]
            p1 = p + f * d[-1]
            R1, g1, A1, ev1 = state(x1, p1)
            if np.all(np.isfinite(R1)) and np.linalg.norm(np.r_[R1, ev1 / ro]) < 2 * size:
                break
            f /= 2
        else:
            return None
        x, p, R, g, A, ev = x1, p1, R1, g1, A1, ev1


def impose(S: Solid3D, U: np.ndarray, p: float, eps_s: float, *, steps: int = 8, tol=1e-7):
    """Carry the equilibrium (U, p) of ``S`` at its cap shift to ``eps_s``
    (:meth:`Solid3D.set_imperfection`) in ``steps`` equal increments at fixed deformed
    cavity volume, each time keeping the deformed positions and re-establishing
    equilibrium: returns (U, p, Newton iterations)."""
    x = S.Xs + U
    vt = S.volume(U)
    e0, its = S.eps_s, 0
    for k in range(1, steps + 1):
        S.set_imperfection(e0 + (eps_s - e0) * k / steps)
        got = equilibrium(S, (x - S.Xs).ravel(), p, vt, tol=tol, max_iter=20)
        if got is None:
            raise SolverError(f"the 3D model lost equilibrium while the imperfection was "
                              f"raised to {S.eps_s:g} r_o")
        xf, p, n = got
        its += n
        x = S.Xs + xf.reshape(-1, 3)
    return x - S.Xs, p, its


def trace(S: Solid3D, U: np.ndarray, p: float, dv: float, *, v_end: float,
          tol: float = 1e-7, max_iter: int = 12, max_steps: int = 400,
          progress=None) -> Trace3D:
    """Trace the stroke from displacements U (nnode, 3), near equilibrium at about pressure
    p (kPa), in volume steps of ``dv`` (mm^3, signed) with volume control, until the
    pressure has passed its first extremum (a minimum on deflation, dv < 0, a maximum on
    inflation) by 5 % of its change from the start to there, or the added volume reaches
    ``v_end`` (mm^3). A step that does not converge is halved, down to 1/16; then the trace
    ends ("stuck"). Equilibrium: largest residual force below ``tol`` G r_o^2 and the volume
    within 1e-10 r_o^3. The first state is brought to equilibrium at its own volume.
    ``progress`` is called with each new row: (added volume mm^3, p kPa, asymmetry mm,
    lateral displacement of the cap's top mm)."""
    import time

    ro = S.g.ro_mm
    t0 = time.perf_counter()
    newton = [0]
    x = U.ravel().copy()

    def solve(x, p, vt):
        got = equilibrium(S, x, p, vt, tol=tol, max_iter=max_iter)
        if got is not None:
            newton[0] += got[2]
            return got[:2]
        return None

    vt = S.volume(U)
    got = solve(x, p, vt)
    if got is None:
        raise SolverError("the 3D model found no equilibrium at the starting state")
    x, p = got
    rows = [(vt - S.v0, p, S.asymmetry(x.reshape(-1, 3)), x.reshape(-1, 3)[S.apex, 0])]
    prev = None
    end = "steps"
    for _ in range(max_steps):
        h = dv
        for _half in range(5):
            # secant predictor from the last two states
            if prev is not None:
                xp, pp, vp = prev
                f = h / (vt - vp)
                x_try, p_try = x + f * (x - xp), p + f * (p - pp)
            else:
                x_try, p_try = x, p
            got = solve(x_try, p_try, vt + h)
            if got is not None:
                break
            h /= 2
        if got is None:
            end = f"stuck at V/r_o^3 = {(vt - S.v0) / ro ** 3:.4f}"
            break
        prev = (x, p, vt)
        x, p = got
        vt += h
        Uc = x.reshape(-1, 3)
        rows.append((vt - S.v0, p, S.asymmetry(Uc), Uc[S.apex, 0]))
        if progress is not None:
            progress(rows[-1])
        q = np.sign(dv) * np.array([r[1] for r in rows])  # rising towards the extremum
        k = int(np.argmax(q))
        if k < len(q) - 1 and q[k] - q[-1] > 0.05 * (q[k] - q[0]):
            end = "past minimum" if dv < 0 else "past maximum"
            break
        if (vt - S.v0 - v_end) * np.sign(dv) >= 0:
            end = "volume end"
            break
    a = np.array(rows)
    return Trace3D(a[:, 0], a[:, 1], a[:, 2], a[:, 3], newton[0], time.perf_counter() - t0, end)
