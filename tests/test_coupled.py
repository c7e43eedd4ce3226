"""The Fourier-coupled shell model (issue #9, part 2): consistency with the axisymmetric model
and with _fourier's mode stiffnesses at zero amplitude, derivatives at finite amplitude, and
the cavity volume against an independent triangulated surface."""

import warnings

import numpy as np
import pytest

from snapbench.design.shell._coupled import CoupledModel
from snapbench.design.shell._fourier import ModeStiffness
from snapbench.design.shell.geometry import Geometry
from snapbench.design.shell.model import ShellModel, simulate

warnings.filterwarnings("ignore", module="felupe")


@pytest.fixture(scope="module")
def loaded():
    """The (46 deg, 0.144) shell on a coarse mesh and an equilibrium of its inflation."""
    m = ShellModel(Geometry(46, 1.44), n_thick=2)
    c = simulate(m, until="pmax", keep_states=True)
    k = len(c.infl["p"]) // 2
    x0 = c.states["infl"][k].ravel()[m.dof1]
    return m, x0, float(c.infl["p"][k])


def test_zero_amplitude_reproduces_the_axisymmetric_model(loaded):
    m, x0, p = loaded
    C = CoupledModel(m, (0, 1, 2, 3))
    x = C.embed(x0)
    force = m.material.g_kpa * m.g.ro_mm ** 2
    r0, r = m.residual(x0, p), C.residual(x, p)
    # the axisymmetric equilibrium is one of the coupled model, to the tracer's tolerance
    assert np.abs(r0).max() / force < 1e-7
    assert np.abs(r[:m.n] - r0).max() / force < 1e-12
    assert np.abs(r[m.n:]).max() / force < 1e-12
    assert C.energy(x) == pytest.approx(m.energy(x0), rel=1e-12)
    assert C.volume(x) == pytest.approx(m.volume(x0), rel=1e-12)
    assert C.amplitude(x) == 0.0


def test_tangent_at_zero_amplitude_is_the_axisymmetric_and_fourier_blocks(loaded):
    m, x0, p = loaded
    C = CoupledModel(m, (0, 1, 3))
    K = C.tangent(C.embed(x0), p)[0].toarray()
    K0 = m.tangent(x0, p)[0].toarray()
    scale = np.abs(K0).max()
    n0 = m.n
    assert np.abs(K[:n0, :n0] - K0).max() / scale < 1e-12
    for k in (1, 3):
        first, count = C.blocks[C.harmonics.index(k)]
        Kk = ModeStiffness(m, k).matrix(m._put(x0), p).toarray()
        assert np.abs(K[first:first + count, first:first + count] - Kk).max() / scale < 1e-12
        rest = np.ones(C.n, bool)
        rest[first:first + count] = False
        assert np.abs(K[first:first + count][:, rest]).max() / scale < 1e-12  # decoupled


@pytest.mark.parametrize("harmonics", [(0, 1, 2), (0, 3, 6)])
def test_residual_and_tangent_match_finite_differences_off_axisymmetry(loaded, harmonics):
    m, x0, p = loaded
    C = CoupledModel(m, harmonics)
    rng = np.random.default_rng(7)
    x = C.embed(x0)
    x[m.n:] = 0.002 * m.g.ro_mm * rng.standard_normal(C.n - m.n)  # a non-axisymmetric state
    assert C.amplitude(x) > 0.005 * m.g.ro_mm
    R = C.residual(x, p)
    K, _, g = C.tangent(x, p)
    h = 1e-6
    for _ in range(2):
        d = rng.standard_normal(C.n)
        pot = [C.energy(x + s * h * d) - p * C.volume(x + s * h * d) for s in (1, -1)]
        assert (pot[0] - pot[1]) / (2 * h) == pytest.approx(R @ d, rel=1e-6)
        vol = [C.volume(x + s * h * d) for s in (1, -1)]
        assert (vol[0] - vol[1]) / (2 * h) == pytest.approx(g @ d, rel=1e-6)
        dR = (C.residual(x + h * d, p) - C.residual(x - h * d, p)) / (2 * h)
        assert np.abs(dR - K @ d).max() < 1e-6 * np.abs(dR).max()
    assert abs(K - K.T).max() < 1e-12 * abs(K).max()


def _triangulated_volume(C, x, per_edge=48, angles=720):
    """The cavity volume from the deformed surface itself: the boundary curve sampled along
    each quadratic edge, each harmonic summed at the angle in Cartesian coordinates, and the
    signed tetrahedra of its triangles to a point on the clamped base plane (mm^3)."""
    U = C.expand(x)
    path = C.c.path
    X = C.c.points  # reference (z, r)
    xi = np.linspace(-1.0, 1.0, per_edge + 1)[:-1]
    N = np.stack([xi * (xi - 1) / 2, 1 - xi * xi, xi * (xi + 1) / 2], axis=1)
    pts = []  # (s, angle, 3)
    phi = np.linspace(0.0, 2 * np.pi, angles, endpoint=False)
    ks = np.array(C.harmonics, float)
    cos, sin = np.cos(np.outer(phi, ks)), np.sin(np.outer(phi, ks))
    edges = [(path[2 * e], path[2 * e + 1], path[2 * e + 2]) for e in range(path.size // 2)]
    for nodes in edges:
        for wts in N:
            zr = sum(wts[j] * X[nodes[j]] for j in range(3))
            uh = sum(wts[j] * U[:, nodes[j], :] for j in range(3))  # (nh, 3)
            uz = cos @ uh[:, 0]
            ur = cos @ uh[:, 1]
            up = sin @ uh[:, 2]
            rho = zr[1] + ur
            pts.append(np.stack([rho * np.cos(phi) - up * np.sin(phi),
                                 rho * np.sin(phi) + up * np.cos(phi), zr[0] + uz], axis=1))
    last = path[-1]
    uh = U[:, last, :]
    rho = X[last, 1] + cos @ uh[:, 1]
    end = np.stack([rho * np.cos(phi) - sin @ uh[:, 2] * np.sin(phi),
                    rho * np.sin(phi) + sin @ uh[:, 2] * np.cos(phi),
                    X[last, 0] + cos @ uh[:, 0]], axis=1)
    pts.append(end)
    P = np.array(pts)
    o = np.array([0.0, 0.0, X[path[0], 0]])
    a, b = P[:-1] - o, P[1:] - o
    a2, b2 = np.roll(a, -1, axis=1), np.roll(b, -1, axis=1)
    vol = (np.einsum("ijk,ijk->ij", a, np.cross(b, b2))
           + np.einsum("ijk,ijk->ij", a, np.cross(b2, a2))).sum() / 6.0
    return vol


def test_cavity_volume_at_finite_amplitude_matches_the_triangulated_surface(loaded):
    m, x0, p = loaded
    C = CoupledModel(m, (0, 1, 2))
    rng = np.random.default_rng(3)
    x = C.embed(x0)
    x[m.n:] = 0.01 * m.g.ro_mm * rng.standard_normal(C.n - m.n)
    v_axi, v = C.volume(C.embed(x0)), C.volume(x)
    t_axi, t = _triangulated_volume(C, C.embed(x0)), _triangulated_volume(C, x)
    assert abs(v - v_axi) > 1e-3 * abs(v_axi)  # the amplitude changes the volume
    assert abs(t) == pytest.approx(abs(v), rel=5e-5)  # the triangles: 1.5e-5 here
    # the change the amplitude makes, both ways: the triangles' error cancels in it
    assert abs(t - t_axi) == pytest.approx(abs(v - v_axi), rel=1e-3)


def test_seeded_imperfection_holds_the_state_displaced_in_the_softest_mode(loaded):
    m, x0, p = loaded
    C = CoupledModel(m, (0, 3))
    size = 1e-3 * m.g.ro_mm
    w = C.seed(3, size, m._put(x0), p)
    assert np.abs(w).max() == pytest.approx(size)
    # at the seeding state the load's linear response is the mode's displacement itself
    import scipy.sparse.linalg as spla

    K = C.tangent(C.embed(x0), p)[0]
    du = spla.spsolve(K.tocsc(), -C.residual(C.embed(x0), p))
    assert np.abs(C.part(du, 3) - w).max() < 1e-6 * size
    assert np.abs(du[:m.n]).max() < 1e-3 * size  # the axisymmetric part barely moves


def test_bad_harmonics_are_refused(loaded):
    m = loaded[0]
    for bad in [(1, 2), (0, 0, 1), (0, -1)]:
        with pytest.raises(ValueError, match="harmonics"):
            CoupledModel(m, bad)
    with pytest.raises(ValueError, match="angles"):
        CoupledModel(m, (0, 1, 4), angles=5)


# --- following a stroke off the axisymmetric path (branch.follow) --------------------------

@pytest.fixture(scope="module")
def buckled():
    """The thin cone (39.7 deg, 0.066) at 4 across: it buckles (n = 3) on inflation well below
    its axisymmetric maximum; the stroke followed with harmonics 0, 3, 6 (about 30 s)."""
    from snapbench.design.shell.branch import follow

    m = ShellModel(Geometry(39.7, 0.66), n_thick=4)
    c = simulate(m, modes=(3,), keep_states=True, until="pmax")
    return m, c, follow(m, c, "infl", harmonics=(0, 3, 6), keep_states=True)


def test_followed_stroke_leaves_axisymmetry_where_the_mode_is_lost(buckled):
    from snapbench.design.shell.branch import SEED

    m, c, b = buckled
    seed = SEED * m.g.ro_mm
    n, va, _ = c.asym["infl"]
    assert n == 3 and b.mode == 3 and b.end == "extremum"
    assert b.seeded_at < va
    before = b.v < va
    # the seed holds the first state displaced by its size; until the loss the pressure is
    # the axisymmetric path's, though the buckles already grow as the mode softens
    assert b.amplitude[0] == pytest.approx(seed, rel=0.02)
    early = b.v < va - 0.02 * m.g.ro_mm ** 3
    assert early.sum() >= 2
    p_axi = np.interp(b.v[early], c.infl["v"], c.infl["p"])
    assert np.abs(b.p[early] - p_axi).max() < 1e-3 * np.abs(c.infl["p"]).max()
    # the imperfection unfolds the bifurcation: close to it the pressure starts to lag
    p_axi = np.interp(b.v[before], c.infl["v"], c.infl["p"])
    assert np.abs(b.p[before] - p_axi).max() < 0.03 * np.abs(c.infl["p"]).max()
    # past it, the buckles grow to a sizeable fraction of the wall
    assert b.amplitude.max() > 0.5 * m.g.ts_mm
    k = int(np.argmin(np.abs(b.v - b.v_threshold)))
    assert b.amplitude[k] > 50 * seed
    # the threshold is the traced branch's first maximum
    assert b.p_threshold == pytest.approx(b.p.max(), rel=1e-3)
    assert not b.bifurcations  # the seeded path is smooth: no jump onto an unstable branch


def test_followed_states_are_equilibria_of_the_seeded_coupled_model(buckled):
    from snapbench.design.shell.branch import SEED

    m, c, b = buckled
    C = CoupledModel(m, b.harmonics)
    k0 = int(np.flatnonzero(c.infl["v"] == b.seeded_at)[0])
    C.seed(3, SEED * m.g.ro_mm, c.states["infl"][k0], float(c.infl["p"][k0]))
    force = m.material.g_kpa * m.g.ro_mm ** 2
    for x, p, v in b.states[::10]:
        assert np.abs(C.residual(x, p)).max() / force < 1e-7
        assert C.volume(x) == pytest.approx(v, rel=1e-9)


def test_follow_refuses_what_it_cannot_follow(buckled):
    from snapbench.design.shell.branch import follow

    m, c, _ = buckled
    with pytest.raises(ValueError, match="stroke"):
        follow(m, c, "sideways")
    with pytest.raises(ValueError, match="does not lose stability"):
        follow(m, c, "defl")
    plain = simulate(m, modes=(3,), until="pmax")
    with pytest.raises(ValueError, match="keep_states"):
        follow(m, plain, "infl")
