"""Shell model (S1, S4): geometry checks, the FE model's consistency, dimensional analysis."""

import subprocess
import sys
import warnings

import numpy as np
import pytest

from snapbench.design.shell.geometry import Geometry, GeometryError, mesh
from snapbench.design.shell.model import Material, ShellModel, simulate, thresholds

warnings.filterwarnings("ignore", module="felupe")
CLI = [sys.executable, "-m", "snapbench.cli"]


def test_eq1_thickness_limit_matches_the_paper():
    # S1: "the highest value for theta_s is 60 deg which ... results in a maximum possible
    # t_s/r_o of 0.45" (our fillet radii: rho_o - rho_i = 0.1 r_o, docs/shell-model.md)
    g = Geometry(60, 1.0)
    assert g.ts_limit_mm / g.ro_mm == pytest.approx(0.45, abs=0.005)
    with pytest.raises(GeometryError, match="eq. 1"):
        Geometry(60, 4.6)


@pytest.mark.parametrize("kwargs,needle", [
    ({"theta_deg": 80, "ts_mm": 1.0}, "theta_s"),
    ({"theta_deg": 40, "ts_mm": -1.0}, "positive"),
    ({"theta_deg": float("nan"), "ts_mm": 1.0}, "theta_deg"),
    ({"theta_deg": 40, "ts_mm": 1.0, "ri_mm": 9.0}, "r_i"),
])
def test_invalid_geometries_are_named(kwargs, needle):
    with pytest.raises(GeometryError, match=needle):
        Geometry(**kwargs)


def test_mesh_is_valid_at_the_domain_edges():
    for th in (20, 55, 60):
        for ts in (0.05, 0.20):
            m = mesh(Geometry(th, ts * 10), n_thick=2)
            p = m.points[m.cells]
            # counter-clockwise cells (positive area) everywhere
            area = 0.5 * ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
                          - (p[:, 2, 0] - p[:, 0, 0]) * (p[:, 1, 1] - p[:, 0, 1]))
            assert np.all(area > 0), (th, ts)



@pytest.mark.parametrize("length,first", [(3.0, 0.288), (3.0, 0.1), (3.0, 2.0), (1.0, 0.9)])
def test_wall_cells_widen_away_from_the_hinge(length, first):
    from snapbench.design.shell.geometry import WALL_GROWTH, _graded

    w = np.diff(_graded(length, first, WALL_GROWTH)) * length
    assert len(w) >= 2 and w.sum() == pytest.approx(length)
    ratio = w[1:] / w[:-1]
    assert np.allclose(ratio, ratio[0]) and 1.0 <= ratio[0] <= WALL_GROWTH + 1e-12
    # the first cell is no wider than asked (it is narrower only when the ratio hits 1)
    assert w[0] <= first * (1 + 1e-9) or np.isclose(ratio[0], 1.0)

@pytest.mark.parametrize("theta, ts_mm", [(20, 0.5), (46, 1.44), (55, 2.0), (60, 4.0)])
def test_rounded_hinges_put_the_corners_on_their_arcs_and_keep_cells_valid(theta, ts_mm):
    import math

    from snapbench.design.shell.geometry import _boundary_nodes

    g = Geometry(theta, ts_mm)
    sharp, round_ = mesh(g, n_thick=4), mesh(g, n_thick=4, rounded=True)
    assert np.array_equal(sharp.cells, round_.cells)
    # every cell keeps a positive area (counter-clockwise corners)
    p = round_.points[round_.cells]
    area = 0.5 * np.sum(p[:, :, 0] * np.roll(p[:, :, 1], -1, 1)
                        - np.roll(p[:, :, 0], -1, 1) * p[:, :, 1], axis=1)
    assert area.min() > 0.05 * np.median(area)
    # the corner on the cavity side of the inner hinge has moved onto its rho_o arc: it is
    # rho_o (1/cos(theta/2) - 1) inside the sharp corner, along the bisector
    L = sharp.landmarks
    k = int(np.argmin(np.hypot(*(sharp.points - (L["rl"], L["zcb"])).T)))
    moved = np.hypot(*(round_.points[k] - sharp.points[k]))
    rho_o = g.rho_o_over_ro * g.ro_mm
    assert moved == pytest.approx(rho_o * (1 / math.cos(math.radians(theta) / 2) - 1), rel=1e-6)
    # boundary nodes away from the hinges stay where they were
    b = _boundary_nodes(sharp.cells)
    far = np.min([np.hypot(*(sharp.points[b] - c).T) for c in
                  ((L["rl"], L["zcb"]), (L["ru"], L["zct"]), (L["ro"], L["zw"]),
                   (L["ro"], L["hw"]))], axis=0) > 3.0 * g.ro_mm / 10 * 1.5
    assert np.allclose(round_.points[b][far], sharp.points[b][far])


def test_rounded_hinges_cycle_and_the_cavity_path_is_walked_from_the_mesh():
    g = Geometry(46, 1.44)
    sharp = ShellModel(g, n_thick=2)
    rounded = ShellModel(g, n_thick=2, rounded=True)
    for m in (sharp, rounded):  # wall's base to the axis, one chain
        rz = m.rz[m.path_nodes]
        assert rz[0, 0] == pytest.approx(g.ro_mm) and rz[0, 1] == pytest.approx(0.0)
        assert rz[-1, 0] == pytest.approx(0.0, abs=1e-12)
        assert np.all(np.hypot(*np.diff(rz, axis=0).T) > 0)
    c = simulate(rounded)
    r = thresholds(c)
    assert r["p_max_over_g"] and r["p_min_over_g"] is not None and c.closure_error < 1e-4


def test_pressure_load_is_the_volume_derivative_and_the_tangent_is_exact():
    model = ShellModel(Geometry(46, 1.44), n_thick=1)
    rng = np.random.default_rng(0)
    x = rng.normal(0, 1e-3, model.n)
    dx = rng.normal(0, 1, model.n)
    dx /= np.linalg.norm(dx)
    e = 1e-6
    R0 = model.residual(x, 0.02)
    K, fp, g = model.tangent(x, 0.02)
    dv = (model.volume(x + e * dx) - model.volume(x - e * dx)) / (2 * e)
    assert g @ dx == pytest.approx(dv, rel=1e-6)
    Rp, Rm = model.residual(x + e * dx, 0.02), model.residual(x - e * dx, 0.02)
    assert np.linalg.norm((Rp - Rm) / (2 * e) - K @ dx) < 1e-6 * np.linalg.norm(K @ dx)
    assert np.linalg.norm(model.residual(x, 0.0201) - R0 - 1e-4 * fp) < 1e-9 * np.linalg.norm(fp)


def test_compiled_kernel_evaluates_felupes_equations():
    # the compiled residual and tangent are felupe's SolidBodyNearlyIncompressible plus the
    # follower pressure, to rounding, at a deformed state
    g = Geometry(46, 1.44)
    fast, ref = ShellModel(g, n_thick=2), ShellModel(g, n_thick=2, backend="felupe")
    x = np.random.default_rng(1).normal(0, 0.02, fast.n)
    for p in (0.0, 0.05):
        r, r0 = fast.residual(x, p), ref.residual(x, p)
        assert np.abs(r - r0).max() < 1e-12 * np.abs(r0).max()
        K, K0 = fast.tangent(x, p)[0], ref.tangent(x, p)[0]
        assert abs(K - K0).max() < 1e-12 * abs(K0).max()


def test_cell_kernel_blocks_agree_and_flag_inverted_cells():
    # the cell loop split into parallel blocks gives the one-block answer, and a cell turned
    # inside out in any block still makes the whole evaluation NaN
    from snapbench.design.shell._axisym import cells

    m = ShellModel(Geometry(46, 1.44), n_thick=2)
    c = m._c
    u = m._put(np.random.default_rng(3).normal(0, 0.02, m.n)).copy()
    out = {}
    for nblock in (1, 2, 3):
        fe, ke = np.empty_like(c.fe), np.empty_like(c.ke)
        energy = cells(u, c.conn, c.dhdX, c.h, c.R, c.dA, c.V, c.mu, c.bulk, True, fe, ke,
                       nblock)
        out[nblock] = (energy, fe, ke)
    e1, fe1, ke1 = out[1]
    for energy, fe, ke in (out[2], out[3]):
        assert energy == pytest.approx(e1, rel=1e-13)
        assert np.array_equal(fe, fe1) and np.array_equal(ke, ke1)
    last = c.conn[-1]  # a node of the last cell only, in the last block
    bad = u.copy()
    bad[last, 1] = -bad[last, 1] - 50.0
    for nblock in (1, 2):
        assert np.isnan(cells(bad, c.conn, c.dhdX, c.h, c.R, c.dA, c.V, c.mu, c.bulk, False,
                              np.empty_like(c.fe), np.empty_like(c.ke), nblock))


def test_condensed_newton_step_is_the_full_one():
    # eliminating the cells' centre nodes changes the cost of a step, not the step
    from snapbench.design.shell.model import _newton_step

    g = Geometry(46, 1.44)
    fast, ref = ShellModel(g, n_thick=2), ShellModel(g, n_thick=2, backend="felupe")
    rng = np.random.default_rng(2)
    x = rng.normal(0, 0.02, fast.n)
    c = np.r_[rng.normal(0, 1, fast.n), 0.3, 0.7]  # an arclength-like row on every dof
    shift = np.abs(rng.normal(0, 1, fast.n))
    force = rng.normal(0, 1e-3, fast.n)
    for kw in ({}, {"shift": shift, "force": force}):
        a = _newton_step(fast.linearise(x, 0.03, **kw), c, 1e-3, -2e-3)
        b = _newton_step(ref.linearise(x, 0.03, **kw), c, 1e-3, -2e-3)
        assert np.abs(a[0] - b[0]).max() < 1e-9 * np.abs(b[0]).max()
        assert a[1] == pytest.approx(b[1], rel=1e-9) and a[2] == pytest.approx(b[2], rel=1e-9)
        assert a[3]() == b[3]()


def test_ldl_factorisation_solves_and_signs_as_lu_does():
    # LDL^T without pivoting, reused symbolic analysis: the same solutions and det sign as
    # SuperLU on definite and indefinite stiffnesses, and a stale factor is refused
    from snapbench.design.shell.model import _LU

    m = ShellModel(Geometry(46, 1.44), n_thick=2)
    rng = np.random.default_rng(5)
    x = rng.normal(0, 0.02, m.n)
    K0 = m.linearise(x, 0.0).K
    lowest = np.sort(np.linalg.eigvalsh(K0.toarray()))
    counts = set()
    for cut in (lowest[0] - 1.0, lowest[2] + 1e-3, lowest[5] + 1e-3):
        L = m.linearise(x, 0.0, shift=np.full(m.n, -cut))
        k = int(np.count_nonzero(np.linalg.eigvalsh(L.K.toarray()) < 0))
        counts.add(k)
        ldl, lu = L.factor(), _LU(L.K)
        b = rng.normal(size=L.K.shape[0])
        assert np.abs(ldl.solve(b) - lu.solve(b)).max() < 1e-8 * np.abs(lu.solve(b)).max()
        assert ldl.sign == lu.sign == (-1) ** k
    assert len({k % 2 for k in counts}) == 2 and 0 in counts
    first = m.linearise(x, 0.0).factor()
    m.linearise(x, 0.01).factor()
    with pytest.raises(RuntimeError, match="stale"):
        first.solve(b)


def test_unloaded_state_is_stable():
    from snapbench.design.shell.model import _newton_step

    m = ShellModel(Geometry(46, 1.44), n_thick=2)
    fixed = np.r_[np.zeros(m.n), 0.0, 1.0]
    assert _newton_step(m.linearise(np.zeros(m.n), 0.0), fixed, 0.0, 1.0, residual=False)[3]() == 1


def _pmax(ro=10.0, g=1.0):
    model = ShellModel(Geometry(46, 0.144 * ro, ro_mm=ro, ri_mm=0.2 * ro), Material(g_kpa=g),
                       n_thick=1)
    return thresholds(simulate(model, until="pmax"))


def test_dimensional_analysis():
    base = _pmax()
    big = _pmax(ro=20.0)
    stiff = _pmax(g=262.0)
    assert base["p_max_over_g"] is not None
    # p/G and V/r_o^3 do not change with the size ...
    assert big["p_max_over_g"] == pytest.approx(base["p_max_over_g"], rel=1e-6)
    assert big["v_pmax_over_ro3"] == pytest.approx(base["v_pmax_over_ro3"], rel=1e-6)
    # ... and pressures scale with G
    assert stiff["p_max_over_g"] == pytest.approx(base["p_max_over_g"], rel=1e-6)


def test_simulate_cli_bad_input_exits_2():
    r = subprocess.run(CLI + ["design", "simulate", "--theta", "46", "--ts-ratio", "0.9"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "eq. 1" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run(CLI + ["design", "simulate", "--theta", "46", "--ts-ratio", "0.1",
                              "--ro", "ten"], capture_output=True, text=True)
    assert r.returncode == 2 and "--ro" in r.stderr


@pytest.fixture(scope="module")
def cycle():
    """One whole cycle on a coarse mesh: snaps, both strokes, closure."""
    return simulate(ShellModel(Geometry(46, 1.44), n_thick=2))


def test_the_cycle_snaps_twice_and_closes(cycle):
    r = thresholds(cycle)
    assert r["p_max_over_g"] and r["p_min_over_g"] and r["v_max_over_ro3"] and r["v_min_over_ro3"]
    # hysteresis: the deflation snap comes at a smaller volume, and p_min below p_max
    assert r["v_min_over_ro3"] < r["v_max_over_ro3"] and r["p_min_over_g"] < r["p_max_over_g"]
    assert cycle.closure_error < 1e-4  # deflation is back at p = 0 at the starting volume
    # p_max is read where it happens, not at the end of inflation (which regains it)
    i = int(np.argmin(np.abs(cycle.infl["v"] - r["v_pmax_over_ro3"] * 1000.0)))
    assert cycle.infl["p"][i] == pytest.approx(r["p_max_over_g"], rel=0.01)


def test_inflation_reaches_the_everted_branch(cycle):
    # S4.5: inflation goes on until the everted branch is back at p_max, and 5 % further in
    # volume, so deflation starts on the everted branch
    r = thresholds(cycle)
    v_land = r["v_pmax_over_ro3"] + r["dv_pmax_over_ro3"]
    assert cycle.infl["p"][-1] > r["p_max_over_g"]
    assert cycle.infl["v"][-1] / 1000.0 == pytest.approx(1.05 * v_land, abs=0.06)
    # p_min is on the everted side, beyond the inflation snap's volume
    assert r["v_pmin_over_ro3"] > r["v_max_over_ro3"]


def test_p_min_is_the_lowest_minimum_before_the_snap_back():
    """A fold on the everted branch is a small snap of a pressure-controlled deflation, which
    stays extended: p_min is the deeper minimum below it, not the fold's."""
    from snapbench.design.shell.model import Curve

    v = np.linspace(0.0, 2.0, 81)
    p_in = np.where(v < 0.8, np.sin(v / 0.8 * np.pi / 2), 0.3 + 0.6 * (v - 0.8) ** 2)
    vd = v[::-1]
    everted = 0.35 + 0.5 * (vd - 1.0) ** 2 - 0.12 * np.exp(-((vd - 1.6) / 0.05) ** 2)
    p_out = np.where(vd > 0.5, everted, np.sin(vd / 0.8 * np.pi / 2))
    z = np.zeros_like(v)
    c = Curve(Geometry(46, 0.144, ro_mm=1.0, ri_mm=0.2), Material(), {"p": p_in, "v": v, "y": v, "u": z},
              {"p": p_out, "v": vd, "y": vd, "u": z}, 1.0, 0.8, 0.5, 0.0, 0.0, 0, 0)
    r = thresholds(c)
    assert r["p_min_over_g"] == pytest.approx(0.35, abs=1e-3)
    assert r["v_pmin_over_ro3"] == pytest.approx(1.0, abs=0.02)


def test_no_silent_jump_to_another_branch(cycle):
    """Below the deflation snap, deflation lands back on the inflation branch: the same
    pressure at the same volume (a wrong branch would differ)."""
    vi, pi = cycle.infl["v"], cycle.infl["p"]
    vd, pd = cycle.defl["v"][::-1], cycle.defl["p"][::-1]
    v_low = 0.8 * cycle.v_snap_defl
    grid = np.linspace(0.05 * v_low, v_low, 20)
    a = np.interp(grid, vi[: np.argmax(pi) + 1], pi[: np.argmax(pi) + 1])
    keep = vd <= cycle.v_snap_defl
    b = np.interp(grid, vd[keep], pd[keep])
    assert np.max(np.abs(a - b)) < 1e-3 * np.max(pi)


def test_a_snap_whose_rests_keep_failing_lands_where_it_stalled_if_that_is_stable(monkeypatch):
    """Beside a soft mode (Table S5's D4 on deflation) the damped snap stops within its
    steps' tolerance of an equilibrium and no static Newton step improves on it: after
    STALLED_RESTS failed rests the stalled state is taken if it is a stable equilibrium to
    that tolerance, and noted; without that the snap fails."""
    from snapbench.design.shell import model as M

    model = ShellModel(Geometry(46, 1.44), n_thick=1)
    monkeypatch.setattr(M._Tracer, "_rest", lambda self, u, p, vt: None)  # Newton never rests
    T = M._Tracer(model, 0.05, 1e-8, 8)
    s0 = M._State(np.zeros(model.n), 0.0, model.volume(np.zeros(model.n)))
    s = T.snap(s0, 0.005 * T.ro3)  # a small inflation, on the stable first branch
    assert len(T.stalled) == 1 and s.v == pytest.approx(s0.v + 0.005 * T.ro3)
    R = model.residual(s.x, s.p)
    assert T._err(R, model.volume(s.x) - s.v) < 100 * T.tol and s.p > 0
    monkeypatch.setattr(M, "STALLED_RESTS", 10 ** 9)
    with pytest.raises(M.SolverError, match="did not come to rest"):
        M._Tracer(model, 0.05, 1e-8, 8).snap(s0, 0.005 * T.ro3, max_steps=200)


def test_kept_states_are_the_recorded_ones_and_leave_the_path_alone(cycle, tmp_path):
    model = ShellModel(Geometry(46, 1.44), n_thick=2)
    kept = simulate(model, keep_states=True)
    assert cycle.states is None  # not kept unless asked
    for stroke in ("infl", "defl"):
        a, b = getattr(cycle, stroke), getattr(kept, stroke)
        assert np.array_equal(a["p"], b["p"]) and np.array_equal(a["v"], b["v"])
        assert len(kept.states[stroke]) == b["v"].size
    # each kept state is the one its row was read from: its cavity volume and apex
    for stroke in ("infl", "defl"):
        d = getattr(kept, stroke)
        for k in (0, d["v"].size // 2, d["v"].size - 2):
            u = kept.states[stroke][k]
            x = u.ravel()[model.dof1]
            assert model.volume(x) - kept.v0 == pytest.approx(d["v"][k], abs=1e-6)
            assert model.apex_y() == pytest.approx(d["y"][k], abs=1e-9)
    from snapbench.design.figures import plot_shapes

    out = tmp_path / "shapes.png"
    plot_shapes(model, kept, out)
    assert out.stat().st_size > 20_000
    with pytest.raises(ValueError, match="keep_states"):
        plot_shapes(model, cycle, tmp_path / "none.png")


def test_simulate_cli_draws_the_shapes(tmp_path):
    out = tmp_path / "s.svg"
    r = subprocess.run(CLI + ["design", "simulate", "--theta", "46", "--ts-ratio", "0.144",
                              "--mesh", "2", "--shapes", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert out.read_text().lstrip().startswith("<?xml") and "p_min" in out.read_text()
    r = subprocess.run(CLI + ["design", "simulate", "--theta", "46", "--ts-ratio", "0.144",
                              "--mesh", "2", "--shapes", str(tmp_path / "s.txt")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and ".png or .svg" in r.stderr


def test_ogden_with_one_term_alpha_2_is_neo_hooke():
    g = Geometry(46, 1.44)
    nh = thresholds(simulate(ShellModel(g, n_thick=1), until="pmax"))
    og = thresholds(simulate(ShellModel(g, Material(model="ogden", ogden_mu=(1.0,),
                                                     ogden_alpha=(2.0,)), n_thick=1),
                             until="pmax"))
    assert og["p_max_over_g"] == pytest.approx(nh["p_max_over_g"], rel=1e-9)
    with pytest.raises(GeometryError, match="initial shear modulus"):
        Material(model="ogden", ogden_mu=(1.0,), ogden_alpha=(3.0,)).umat()


def test_study_caches_resumes_and_keeps_failures(tmp_path, monkeypatch):
    import json

    from snapbench.design.shell import study

    pts = [study.Point(46.0, 0.144, 1), study.Point(60.0, 0.46, 1)]  # the second breaks eq. 1
    res = study.run_study(pts, tmp_path, workers=1, progress=False)
    assert res[0]["status"] == "ok" and res[0]["p_max_over_g"] > 0
    assert res[1]["status"] == "failed" and "eq. 1" in res[1]["reason"]
    assert len(list(tmp_path.glob("*.json"))) == 2
    # a second run reads the cache: the good point is not simulated again, the failed one is
    calls = []
    real = study.run_point
    monkeypatch.setattr(study, "run_point", lambda p: calls.append(p) or real(p))
    again = study.run_study(pts, tmp_path, workers=1, progress=False)
    assert calls == [pts[1]]
    # (thresholds recomputed from the stored curve, rounded to 1e-10)
    assert again[0]["p_max_over_g"] == pytest.approx(res[0]["p_max_over_g"], rel=1e-6)
    # the dataset ships thresholds, not curves
    out = tmp_path / "d.json"
    study.write_dataset(again, out, {"command": "test"})
    doc = json.loads(out.read_text())
    assert "curve" not in doc["points"][0] and doc["provenance"]["command"] == "test"


def test_study_pool_works_after_this_process_ran_the_kernel(tmp_path):
    # the cell kernel's OpenMP threads make fork() abort the child: the pool spawns instead
    from snapbench.design.shell import study

    simulate(ShellModel(Geometry(46, 1.44), n_thick=1), until="pmax")
    pts = [study.Point(46.0, 0.144, 1), study.Point(40.0, 0.10, 1)]
    res = study.run_study(pts, tmp_path, workers=2, progress=False)
    assert [r["status"] for r in res] == ["ok", "ok"]


@pytest.mark.parametrize("theta,ts", [(60.0, 0.20), (60.0, 0.05), (20.0, 0.05), (55.0, 0.20),
                                      (20.0, 0.20)])
def test_domain_edges_complete_and_close(theta, ts):
    # stress test at the corners of the S6.1 domain and at theta_s = 60 deg (2 across)
    from snapbench.design.shell import study

    r = study.run_point(study.Point(theta, ts, 2))
    assert r["status"] == "ok", r.get("reason")
    assert r["closure_error"] < 1e-4
    if theta == 20.0 and ts == 0.20:  # too shallow and thick to snap: no maximum at all
        assert r["p_max_over_g"] is None and any("no turning point" in n for n in r["notes"])
    else:
        assert r["p_max_over_g"] > 0


def test_surface_crossings_count_where_a_polyline_passes_through_itself():
    from snapbench.design.shell.model import surface_crossings

    assert surface_crossings(np.array([[0, 0], [1, 1], [2, 0], [3, 1]], float)) == 0
    assert surface_crossings(np.array([[0, 0], [1, 1], [1, 0], [0, 1]], float)) == 1
    # a loop, as a fold pushed through itself draws it
    loop = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, -1], [3, -1]], float)
    assert surface_crossings(loop) == 1
    assert surface_crossings(loop[:4]) == 0  # touching ends of neighbours do not count


@pytest.mark.parametrize("theta,ts,folded", [(55, 0.20, True), (25, 0.12, False)])
def test_folds_that_cross_the_cavity_surface_are_flagged(theta, ts, folded):
    # steep thick cones fold at the inner hinge on deflation, and the fold passes through the
    # cavity surface (no self-contact); a shallow one does not fold
    r = thresholds(simulate(ShellModel(Geometry(theta, ts * 10), n_thick=2)))
    assert r["p_min_folded"] is folded
    assert (r["fold_share_defl"] > 0.5) is folded


PUBLISHED_PMAX = [  # (theta_s deg, t_s/r_o, the paper's p_max/G: Fig. 3B, S6.1)
    (46.0, 0.144, 0.0507), (37.8, 0.118, 0.024), (50.5, 0.111, 0.0356),
    pytest.param(39.7, 0.066, 0.0090, marks=pytest.mark.xfail(
        strict=True, reason="+13.8 %: the thin cone buckles (n = 3) below its axisymmetric "
        "maximum, which an axisymmetric model cannot follow (docs/shell-model.md)")),
]


@pytest.mark.parametrize("theta,ts,published", PUBLISHED_PMAX)
def test_pmax_at_the_published_points_within_the_tolerance_of_issue_5(theta, ts, published):
    """The default model's p_max/G against the paper's, within 10 % (issue #5)."""
    model = ShellModel(Geometry(theta, ts * 10.0))
    r = thresholds(simulate(model, until="pmax"))
    assert r["p_max_over_g"] == pytest.approx(published, rel=0.10)


def test_analyze_of_a_simulated_curve_agrees_with_simulate(tmp_path):
    """Two views of one simulation: `design simulate --json` and `analyze` of its own --out
    file give the same thresholds and snap volumes (to the curve's sampling), and a study
    imported from the file carries them; the everted branch here snaps four times on the way
    down, and ◀ is the snap back to the inflation branch in both."""
    import json

    out = tmp_path / "sim.json"
    cli = [sys.executable, "-m", "snapbench.cli"]
    p = subprocess.run(cli + ["design", "simulate", "--theta", "46", "--ts-ratio", "0.144",
                              "--mesh", "4", "--g", "262kPa", "--out", str(out), "--json"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    sim = json.loads(p.stdout)
    p = subprocess.run(cli + ["analyze", str(out), "--json"], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    a = json.loads(p.stdout)
    g, ro3 = 262.0, 1000.0
    # the two read the extremum off the sampled curve differently (model: its own states;
    # analyze: a quadratic over ±6.5 µL): they agree to the sampling, 5e-4
    assert a["p_max_kpa"] / g == pytest.approx(sim["p_max_over_g"], rel=5e-4)
    assert a["p_min_kpa"] / g == pytest.approx(sim["p_min_over_g"], rel=5e-4)
    assert a["dv_pmax_ul"] / ro3 == pytest.approx(sim["dv_pmax_over_ro3"], rel=2e-3)
    assert a["dv_pmin_ul"] / ro3 == pytest.approx(sim["dv_pmin_over_ro3"], rel=2e-3)
    # the model starts a snap from the first state past its turning point, which the curve
    # does not hold; the curve's last state before the jump is at most one continuation step
    # further (0.33 % of the volume here at 4 across, 0.013 % at the default 6)
    iso = a["isochoric"]
    assert iso["v_inflation_ul"] / ro3 == pytest.approx(sim["v_max_over_ro3"], rel=5e-3)
    assert iso["v_deflation_ul"] / ro3 == pytest.approx(sim["v_min_over_ro3"], rel=5e-3)
    from snapbench.design.shell.study import import_simulations

    row = import_simulations([out])[0]
    assert row["status"] == "ok"
    assert row["v_min_over_ro3"] == pytest.approx(sim["v_min_over_ro3"], rel=5e-3)
    assert row["v_max_over_ro3"] == pytest.approx(sim["v_max_over_ro3"], rel=5e-3)


# --- the admissible-path rule (issue #9, part 1), on synthetic strokes --------------------

def _stroke(v, p, fold=None, strain=None):
    n = len(v)
    return {"v": np.asarray(v, float), "p": np.asarray(p, float), "y": np.zeros(n),
            "u": np.zeros(n), "fold": np.zeros(n) if fold is None else np.asarray(fold, float),
            "strain": np.full(n, 0.3) if strain is None else np.asarray(strain, float)}


def _curve(infl, defl=None, snaps=None, asym=None):
    from snapbench.design.shell.model import Curve

    g = Geometry(46, 1.44)
    defl = defl if defl is not None else _stroke([2.0, 1.0, 0.0], [1.0, 0.5, 0.0])
    return Curve(g, Material(), infl, defl, 100.0, None, None, 0.0, 0.0, 0, 0,
                 snaps=snaps or {}, asym=asym or {})


# inflation: p = sin(v) on 0..3 (a maximum of 1 at v = pi/2), volumes in mm^3
_V = np.linspace(0.0, 3.0, 31)


def test_rule_takes_the_first_pressure_maximum_when_the_branch_is_admissible():
    from snapbench.design.shell.model import admissible

    a = admissible(_curve(_stroke(_V, np.sin(_V))), "infl")
    assert a["end"] == "extremum" and a["where"] == "end of stroke"
    assert a["p"] == pytest.approx(1.0, abs=2e-4) and a["v"] == pytest.approx(np.pi / 2, abs=0.01)


@pytest.mark.parametrize("field,why", [("fold", "self-contact"), ("strain", "strain")])
def test_rule_leaves_the_branch_at_the_first_inadmissible_state(field, why):
    from snapbench.design.shell.model import STRAIN_LIMIT, admissible

    bad = np.zeros(_V.size)
    bad[10:] = 1.0 if field == "fold" else STRAIN_LIMIT + 0.1  # from v = 1.0, before the top
    s = _stroke(_V, np.sin(_V), **{field: bad if field == "fold" else 0.3 + bad})
    a = admissible(_curve(s), "infl")
    assert a["end"] == why
    # the last admissible state: row 9, v = 0.9
    assert a["v"] == pytest.approx(0.9) and a["p"] == pytest.approx(np.sin(0.9))


def test_rule_leaves_the_branch_where_a_mode_is_lost_or_at_the_first_fold():
    from snapbench.design.shell.model import admissible

    a = admissible(_curve(_stroke(_V, np.sin(_V)), asym={"infl": (3, 1.05, 0.0)}), "infl")
    assert a["end"] == "mode n=3" and a["v"] == pytest.approx(1.0)
    a = admissible(_curve(_stroke(_V, np.sin(_V)), snaps={"infl": [1.25]}), "infl")
    assert a["end"] == "fold" and a["v"] == pytest.approx(1.2)
    # a mode lost after the maximum leaves the threshold at the maximum
    a = admissible(_curve(_stroke(_V, np.sin(_V)), asym={"infl": (1, 2.5, 0.0)}), "infl")
    assert a["end"] == "extremum" and a["where"] == "mode n=1"


def test_rule_on_deflation_takes_the_first_minimum_before_an_inadmissible_dive():
    from snapbench.design.shell.model import admissible

    v = np.linspace(3.0, 0.0, 31)
    # a shallow minimum of 0.5 at v = 2, then (folded through itself) a dive to -1 at v = 0.5
    p = 0.5 + 0.5 * (v - 2.0) ** 2
    p[v < 1.5] = 0.625 - 1.625 * np.sin(np.pi * (1.5 - v[v < 1.5]) / 2.0)
    fold = (v < 1.45).astype(float)
    c = _curve(_stroke(_V, np.sin(_V)), _stroke(v, p, fold=fold))
    a = admissible(c, "defl")
    assert a["end"] == "extremum" and a["where"] == "self-contact"
    assert a["p"] == pytest.approx(0.5, abs=1e-6) and a["v"] == pytest.approx(2.0, abs=1e-6)
    assert thresholds(c)["p_min_rule_over_g"] == pytest.approx(0.5 / c.material.g_kpa)
    # without the fold flags, the same stroke's threshold is still its first minimum, not
    # its deepest
    a = admissible(_curve(_stroke(_V, np.sin(_V)), _stroke(v, p)), "defl")
    assert a["p"] == pytest.approx(0.5, abs=1e-6)


def test_rule_ends_at_the_earliest_of_its_reasons():
    from snapbench.design.shell.model import STRAIN_LIMIT, admissible

    fold, strain = np.zeros(_V.size), np.full(_V.size, 0.3)
    fold[10:], strain[20:] = 1.0, STRAIN_LIMIT + 0.1  # self-contact before the top, strain after
    s = _stroke(_V, np.sin(_V), fold=fold, strain=strain)
    a = admissible(_curve(s, snaps={"infl": [2.75]}, asym={"infl": (2, 2.2, 0.0)}), "infl")
    assert a["end"] == "self-contact" and a["v"] == pytest.approx(0.9)
