"""Self-contact of the cavity surface (design/_contact.py): the penalty's derivatives, the
candidate pairs, and a cycle whose folds it keeps apart."""

import warnings

import numpy as np
import pytest

from snapbench.design import _contact
from snapbench.design.geometry import Geometry, GeometryError
from snapbench.design.shell import ShellModel, simulate, thresholds

warnings.filterwarnings("ignore", module="felupe")


def _one(y, want_k, eps=0.03):
    """Energy, force (6) and stiffness (6, 6) of one node (0) against one segment (1, 2)."""
    fc, kc = np.zeros((1, 6)), np.zeros((1, 6, 6))
    e = _contact.evaluate(y.reshape(3, 2), np.arange(3), np.array([[0, 1, 2]]),
                          np.array([1.3, 1.0, 1.0]), 7.0, 1.0, eps, want_k, fc, kc)
    return e, fc[0], kc[0]


@pytest.mark.parametrize("r_s, z_s", [(0.4, -0.1),  # over the segment's middle, deep
                                      (0.05, -0.1), (0.97, -0.1),  # over its tapered ends
                                      (-0.1, -0.1), (1.1, -0.1),  # past them, still tapered
                                      (0.4, -0.01)])  # shallower than eps: the smoothed start
def test_penalty_force_and_stiffness_are_its_derivatives(r_s, z_s):
    rng = np.random.default_rng(3)
    # (z, r) per node: the segment runs along r, the material lies at z > 0 (its right side)
    y = (np.array([[z_s, r_s], [0.0, 0.0], [0.05, 1.0]]) + rng.normal(0, 0.01, (3, 2))).ravel()
    e, f, k = _one(y, True)
    assert e > 0
    h = 1e-6
    eye = np.eye(6)
    f_fd = np.array([(_one(y + h * eye[i], False)[0] - _one(y - h * eye[i], False)[0]) / (2 * h)
                     for i in range(6)])
    k_fd = np.array([(_one(y + h * eye[i], False)[1] - _one(y - h * eye[i], False)[1]) / (2 * h)
                     for i in range(6)])
    assert np.abs(f - f_fd).max() < 1e-7 * max(1.0, np.abs(f).max())
    assert np.abs(k - k_fd).max() < 1e-6 * max(1.0, np.abs(k).max())
    assert np.allclose(k, k.T, atol=1e-12)


def test_no_penalty_on_the_cavity_side_or_past_the_taper():
    for y in ([0.1, 0.5, 0, 0, 0, 1],  # on the cavity side (z < 0 is the cavity)
              [-0.1, 1.4, 0, 0, 0, 1],  # past the segment's end and its taper
              [-1.2, 0.5, 0, 0, 0, 1]):  # deeper than the depth (1): across the material
        assert _one(np.array(y, float), True)[0] == 0.0


def test_candidates_skip_a_nodes_own_segments_and_stay_within_the_band():
    path = np.c_[np.linspace(0, 10, 21), np.zeros(21)]  # 0.5 mm apart
    triples, weight = _contact.candidates(path, band=2.0)
    s, a = triples[:, 0], triples[:, 1]
    assert not np.any((s == a) | (s == a + 1))
    assert np.any(s == a - 1) and np.any(s == a + 2)  # a crease may close at one node
    assert np.all(np.abs(path[s, 0] - 0.5 * (path[a, 0] + path[a + 1, 0])) <= 2.0)
    assert weight.shape == (21,) and np.all(weight > 0)


def test_contact_needs_the_compiled_kernel_and_no_mode_check():
    g = Geometry(46, 1.44)
    with pytest.raises(GeometryError, match="compiled"):
        ShellModel(g, n_thick=2, backend="felupe", contact=True)
    with pytest.raises(GeometryError, match="self-contact"):
        simulate(ShellModel(g, n_thick=2, contact=True), modes=(1,))


@pytest.fixture(scope="module")
def folded_pair():
    """(37.8 deg, 0.118) at 4 across, without and with contact (its deflation folds the inner
    hinge through itself without it), and the contact model with the last state its residual
    was evaluated at while a contact was on."""
    g = Geometry(37.8, 1.18)
    held = ShellModel(g, n_thick=4, contact=True)
    touching = []
    residual = held.residual

    def spy(x, p):
        r = residual(x, p)
        if held.contacts().any() and np.all(np.isfinite(r)):
            touching[:] = [(x.copy(), p)]
        return r

    held.residual = spy
    curves = [simulate(ShellModel(g, n_thick=4)), simulate(held)]
    held.residual = residual
    return curves, held, touching


def test_contact_keeps_most_folds_from_crossing(folded_pair):
    (free, held), _, _ = folded_pair
    assert free.defl["fold"].mean() > 0.5  # most deflation states cross themselves without it
    # fewer with it: the soft penalty (KAPPA, EPS) lets the faces overlap by up to ~h/2, and
    # a crease tip narrower than one element still loops (docs/shell-model.md)
    assert held.defl["fold"].mean() < 0.8 * free.defl["fold"].mean()
    assert held.closure_error < 1e-4
    t0, t1 = thresholds(free), thresholds(held)
    # before the fold forms the contact is idle: p_max is the same
    assert t1["p_max_over_g"] == pytest.approx(t0["p_max_over_g"], rel=1e-3)
    # and it does not bring p_min near the paper's 0.012 (docs/shell-model.md)
    assert abs(t1["p_min_over_g"]) < 0.004


def test_contact_force_and_tangent_are_the_energys_derivatives(folded_pair):
    _, model, touching = folded_pair
    assert touching, "no state of the cycle had a contact on"
    x, p = touching[0]
    rng = np.random.default_rng(0)
    x = x + rng.normal(size=model.n) * 1e-4  # off equilibrium, so that R is not ~0
    R = model.residual(x, p)
    assert model.contacts().any()
    K, _, _ = model.tangent(x, p)
    v = rng.normal(size=model.n) * 1e-6
    fd = (model.residual(x + v, p) - model.residual(x - v, p)) / 2
    assert np.abs(K @ v - fd).max() < 1e-5 * np.abs(fd).max()
    # the residual is the gradient of the stored energy (cells + contact) less p dV
    de = (model.energy(x + v) - model.energy(x - v)) / 2
    dv = (model.volume(x + v) - model.volume(x - v)) / 2
    assert (R @ v) == pytest.approx(de - p * dv, rel=1e-5)
