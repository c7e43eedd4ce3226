"""G from the curve: the model's initial slope (one linear solve at the stress-free state),
the simulated actuators' curves that start with it, and a measured run's slope-based G."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import numpy as np
import pytest

from snapbench.analysis.slope import initial_slope, shear_modulus
from snapbench.design.chart import Chart
from snapbench.mocks.physics import synthetic_curve

CLI = [sys.executable, "-m", "snapbench.cli"]


def test_the_models_initial_slope_is_the_first_step_of_its_own_path():
    """r_o^3/G dp/dV at V = 0 from the stress-free tangent agrees with the pressure the model
    needs to hold a small volume (a finite difference along its own equilibrium path)."""
    from scipy.sparse.linalg import spsolve

    from snapbench.design.shell.geometry import Geometry
    from snapbench.design.shell.model import ShellModel, initial_slope as model_slope

    warnings.filterwarnings("ignore", module="felupe")
    m = ShellModel(Geometry(46.0, 1.44), n_thick=4)
    s0 = model_slope(m)
    # one Newton-converged equilibrium at a small pressure: V(p) / p -> the same slope
    x = np.zeros(m.n)
    p = 1e-4
    for _ in range(20):
        r = m.residual(x, p)
        K, _, _ = m.tangent(x, p)
        x = x - spsolve(K.tocsc(), r)
    dv = abs(m.volume(x) - m.volume(np.zeros(m.n)))
    assert p / dv * m.g.ro_mm ** 3 == pytest.approx(s0, rel=1e-3)
    assert s0 == pytest.approx(0.1428, abs=5e-4)


@pytest.mark.parametrize("c", [1.3, 2.0, 2.6])
def test_a_simulated_curve_starts_with_the_slope_it_is_given(c):
    """slope0 sets dp/dV at V = 0 and keeps p_max at v_pmax, whatever the rise's shape."""
    p_max, v_pmax = 10.0, 400.0
    curve = synthetic_curve(p_max, 3.0, v_pmax=v_pmax, v_up=520.0, slope0=c * p_max / v_pmax)
    v, p, _ = curve.branch_arrays(0)
    assert (p[1] - p[0]) / (v[1] - v[0]) == pytest.approx(c * p_max / v_pmax, rel=0.01)
    assert curve.p_max == pytest.approx(p_max, rel=1e-3)
    assert v[np.argmax(p[v < 520])] == pytest.approx(v_pmax, abs=2 * (v[1] - v[0]))


def test_the_initial_slope_of_noisy_strokes():
    """Three loading strokes from rest with 0.05 kPa of noise: the slope within 1 % and its
    standard error honest (the truth within 3 of them)."""
    rng = np.random.default_rng(3)
    true = 0.0374
    curve = synthetic_curve(13.3, 4.3, v_pmax=674.0, v_up=900.0, v_pmin=800.0, v_down=280.0,
                            v_end=2250.0, slope0=true)
    v, p, _ = curve.branch_arrays(0)
    grid = np.arange(0, 850, 2.083)
    one = np.interp(grid, v, p)
    vol = np.concatenate([grid, grid[::-1]] * 3)
    prs = np.concatenate([one, one[::-1] - 0.5] * 3) + rng.normal(0, 0.05, 6 * grid.size)
    s = initial_slope(vol, prs, p_max_kpa=13.3)
    assert s["strokes"] == 3 and s["kpa_per_ul"] == pytest.approx(true, rel=0.01)
    assert abs(s["kpa_per_ul"] - true) < 3 * s["sd_kpa_per_ul"] + 2e-4
    assert initial_slope(vol[:4], prs[:4]) is None


@pytest.mark.parametrize("theta,ts", [(46.0, 0.144), (22.0, 0.06)])
def test_a_pv_run_gives_its_castings_g_from_the_curve_at_its_geometry(tmp_path, theta, ts):
    """At two geometries whose initial slopes differ by 4x, the run's slope-based G is the
    true one within 1 %: the estimate divides by the chart's slope at the actuator's own
    geometry (one that ignored the geometry would be 4x off at one of them)."""
    chart = Chart.load()
    s0 = float(chart.value("slope0", theta, ts))
    out = tmp_path / "r.h5"
    p = subprocess.run(CLI + ["run", "pv", "--out", str(out), "--yes", "--cycles", "2",
                              "--world", "chart", "--actuator",
                              f"id=g theta={theta} ts={ts * 10:.3f}mm ro=10mm material=pdms"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    q = subprocess.run(CLI + ["analyze", str(out), "--json"], capture_output=True, text=True,
                       timeout=120)
    g = json.loads(q.stdout)["g_from_slope"]
    assert g["slope0"] == pytest.approx(s0)
    # the thin shallow one peaks at 2 kPa against 0.05 kPa of sensor noise: its standard
    # error is larger, and honest (the truth within 3 of them)
    assert g["g_kpa"] == pytest.approx(701.0, rel=0.01) and 0 < g["sd_kpa"] < 0.02 * 701.0
    assert abs(g["g_kpa"] - 701.0) < 3 * g["sd_kpa"] + 1.0
    text = subprocess.run(CLI + ["analyze", str(out)], capture_output=True, text=True,
                          timeout=120).stdout
    assert "G from the initial slope: " in text


def test_shear_modulus_from_a_slope():
    g, sd = shear_modulus({"kpa_per_ul": 0.1, "sd_kpa_per_ul": 0.001}, 0.2, 10.0)
    assert (g, sd) == pytest.approx((500.0, 5.0))


def test_the_chart_carries_the_initial_slope_everywhere_it_has_thresholds():
    chart = Chart.load()
    T, S, s0 = chart.field("slope0", 41)
    P = chart.field("p_max", 41)[2]
    assert np.array_equal(np.isfinite(s0), np.isfinite(P))
    assert 0.02 < np.nanmin(s0) < np.nanmax(s0) < 0.25
    # stiffer the thicker and the steeper (a thicker shell bends less)
    assert chart.value("slope0", 40, 0.15) > chart.value("slope0", 40, 0.08)
