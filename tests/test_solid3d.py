"""The 3D felupe check (issue #9, part 3): its cavity volume and derivatives, that it holds
the axisymmetric model's equilibria, and that the coupled model's forces at a random
non-axisymmetric state are the 3D continuum's."""

import warnings

import numpy as np
import pytest

from snapbench.design.shell._coupled import CoupledModel
from snapbench.design.shell.geometry import Geometry
from snapbench.design.shell.model import simulate
from snapbench.design.shell.solid3d import (Solid3D, against_coupled, equilibrium,
                                            impose)

warnings.filterwarnings("ignore", module="felupe")


@pytest.fixture(scope="module")
def coarse():
    """(46 deg, 0.144), two cells across, eight around the half circle, and an equilibrium
    of its inflation (the axisymmetric model on the same cross-section)."""
    S = Solid3D(Geometry(46, 1.44), n_thick=2, n_phi=8, eps_s=0.0)
    c = simulate(S.axi, until="pmax", keep_states=True)
    k = len(c.infl["p"]) // 2
    return S, c.states["infl"][k], float(c.infl["p"][k]), float(c.infl["v"][k] + c.v0)


def test_the_cavity_volume_and_its_derivatives(coarse):
    S, u_axi, _, v_axi = coarse
    # the revolved cavity of the stress-free and of a deformed axisymmetric state: the
    # axisymmetric model's volume (exact there), to the quadratic interpolation of the
    # circle by cells 22.5 deg wide (5e-5 here, 1e-5 at 15 deg)
    assert S.v0 == pytest.approx(S.axi.volume(np.zeros(S.axi.n)), rel=2e-3)
    assert S.volume(S.from_axisymmetric(u_axi)) == pytest.approx(v_axi, rel=2e-3)
    rng = np.random.default_rng(1)
    U = S.from_axisymmetric(u_axi) + 0.05 * rng.standard_normal(S.X.shape)
    g, H = S._volume_derivatives(S.Xs + U)
    dU = 1e-5 * rng.standard_normal(S.X.shape)
    fd = (S.volume(U + dU) - S.volume(U - dU)) / 2
    assert g @ dU.ravel() == pytest.approx(fd, rel=1e-6)
    g1, _ = S._volume_derivatives(S.Xs + U + dU)
    g0, _ = S._volume_derivatives(S.Xs + U - dU)
    hd = H @ dU.ravel()
    assert np.abs((g1 - g0) / 2 - hd).max() < 1e-6 * np.abs(hd).max()


def test_the_revolved_axisymmetric_equilibrium_is_a_3d_equilibrium(coarse):
    S, u_axi, p_axi, _ = coarse
    U = S.from_axisymmetric(u_axi)
    R, _ = S.equations(U, p_axi, with_tangent=False)
    R_off, _ = S.equations(U, 1.1 * p_axi, with_tangent=False)
    # the 10 % wrong pressure is far further off than the revolved equilibrium
    assert np.abs(R).max() < 0.05 * np.abs(R_off).max()
    x, p, its = equilibrium(S, U.ravel(), p_axi, S.volume(U))
    assert p == pytest.approx(p_axi, rel=2e-3)
    assert np.abs(x - U.ravel()).max() < 1e-3 * S.g.ro_mm
    # nothing breaks the symmetry but the cells' ripple around the ring (1.7e-5 r_o)
    assert S.asymmetry(x.reshape(-1, 3)) < 1e-4 * S.g.ro_mm
    # the cap shift of S4.2 carried in: the same volume, the cap off the axis by eps_s r_o
    U2, p2, _ = impose(S, x.reshape(-1, 3), p, 2e-4, steps=2)
    assert S.volume(U2) == pytest.approx(S.volume(x.reshape(-1, 3)), abs=1e-9 * S.g.ro_mm ** 3)
    assert p2 == pytest.approx(p, rel=1e-3)
    assert abs(U2[S.apex, 0]) < 1e-3 * S.g.ro_mm  # the cap moved with its reference


@pytest.mark.parametrize("k", [1, 3])
def test_the_coupled_models_forces_are_the_limit_of_the_3d_continuums(coarse, k):
    # a random non-axisymmetric state (an inflation equilibrium plus random harmonic k of
    # 0.002 r_o): the coupled model's generalised forces and pressure load along a random
    # direction against the 3D model's nodal forces on the same displacement field. The 3D
    # cells interpolate the harmonic quadratically around, so they differ to second order in
    # the cells' width (measured: -0.14 %, -0.036 % for k = 1 and -1.2 %, -0.30 % for k = 3
    # at 7.5 and 3.75 deg; the volume to fourth order), and the limit that Richardson's
    # extrapolation gives is the coupled model's (bench_shell_3d --consistency-only: within 2e-5)
    S0, u_axi, p, _ = coarse
    C = CoupledModel(S0.axi, (0, k))
    rng = np.random.default_rng(k)
    x = C.embed(u_axi.ravel()[S0.axi.dof1])
    x[S0.axi.n:] = 0.002 * S0.g.ro_mm * rng.standard_normal(C.n - S0.axi.n)
    w = rng.standard_normal(C.n)
    err = [against_coupled(Solid3D(S0.g, n_thick=2, n_phi=n_phi, eps_s=0.0), C, x, w, p)
           for n_phi in (24, 48)]
    (f1, l1, v1), (f2, l2, v2) = err
    assert 3.5 < f1 / f2 < 4.5  # second order
    assert abs((4 * f2 - f1) / 3) < 5e-5  # ... towards the coupled model's forces
    assert abs(l2) < 1e-5 and abs((4 * l2 - l1) / 3) < 2e-6
    assert abs(v2) < 1e-7 and abs(v1 / v2) > 12
