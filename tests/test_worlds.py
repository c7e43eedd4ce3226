"""The simulated worlds where the model is wrong (mocks/worlds.py), fixed before the
calibration code: their values at the published points, the bistability boundary, the span,
and how they differ from the chart."""

from __future__ import annotations

import numpy as np
import pytest

from snapbench.design.chart import Chart
from snapbench.design.demonstrator import TABLE_S5
from snapbench.mocks import worlds as W


@pytest.fixture(scope="module")
def chart():
    return Chart.load()


@pytest.mark.parametrize("name", ["paper", "paper-sharp"])
def test_the_paper_worlds_pass_through_the_published_points(chart, name):
    """p_max/G and p_min/G the paper's simulated values at its four published points (the
    two "≈ 0" within 0.0005 G), in both paper worlds."""
    w = W.world(name)
    for theta, ts, p_max, p_min in W.PUBLISHED:
        a, b = (float(x) for x in w.thresholds(chart, theta, ts))
        assert a == pytest.approx(p_max, abs=1e-9)
        assert b == pytest.approx(p_min, abs=1e-9 if p_min else 5e-4)


@pytest.mark.parametrize("name", ["paper", "paper-sharp"])
def test_p_min_is_zero_on_the_bistability_boundary_and_inside_the_papers_span(chart, name):
    """p_min/G < 0 exactly where theta_s^2 r_o/t_s > 7.1, zero on the boundary, and within the
    paper's span -0.003 to 0.101 everywhere on the chart; always below p_max (hysteresis)."""
    w = W.world(name)
    T, S, _ = chart.field("p_max", 121)
    p_max, p_min = w.thresholds(chart, T, S)
    lam = np.radians(T) ** 2 / S
    ok = np.isfinite(p_min)
    assert np.array_equal(p_min[ok] < 0, lam[ok] > W.BOUNDARY)
    assert -0.003 <= np.nanmin(p_min) and np.nanmax(p_min) <= 0.101
    assert np.all(p_min[ok] < W.RATIO_CAP * p_max[ok] + 1e-12)
    # on the boundary itself (theta from lambda = 7.1 at each t_s/r_o)
    ts = np.linspace(0.06, 0.16, 11)
    theta = np.degrees(np.sqrt(W.BOUNDARY * ts))
    inside = np.isfinite(np.asarray(chart.value("p_max", theta, ts), float))
    assert inside.sum() >= 5
    assert np.allclose(w.thresholds(chart, theta[inside], ts[inside])[1], 0.0, atol=1e-12)


def test_paper_sharp_rises_steeply_where_paper_is_smooth(chart):
    """Across the boundary the sharp world's p_min rises by most of its range within
    delta lambda = 0.5, where the smooth world has barely begun."""
    ts = 0.1
    lam = W.BOUNDARY - np.array([0.15, 0.65])
    theta = np.degrees(np.sqrt(lam * ts))
    smooth = W.world("paper").thresholds(chart, theta, [ts, ts])[1]
    sharp = W.world("paper-sharp").thresholds(chart, theta, [ts, ts])[1]
    assert abs(sharp[0]) < 1e-12 and sharp[1] > 5 * smooth[1] > 0


def test_the_paper_world_plays_ode_to_joy_at_table_s5_and_the_chart_does_not_separate_it(chart):
    """At the paper's own piano geometries, `paper` has the orderings of Table S5 and
    p_min levels kPa apart; the chart's p_min there are within 1.1 kPa of each other."""
    w = W.world("paper")
    th = {k: [float(x) * 701 for x in w.thresholds(chart, *v)] for k, v in TABLE_S5.items()}
    assert sorted(th, key=lambda k: th[k][0]) == ["G4", "A4", "D4", "B4", "C5", "D5"]
    assert sorted(th, key=lambda k: th[k][1]) == ["D4", "G4", "A4", "B4", "C5", "D5"]
    pmin = sorted(v[1] for v in th.values())
    assert min(np.diff(pmin)) > 1.8  # S8's gap
    cp = sorted(float(chart.value("p_min", *v)) * 701 for v in TABLE_S5.values())
    assert max(cp) - min(cp) < 2.0


def test_the_chart_world_is_the_chart(chart):
    T, S, P = chart.field("p_max", 31)
    a, b = W.world("chart").thresholds(chart, T, S)
    assert np.array_equal(a, P, equal_nan=True)
    assert np.array_equal(b, chart.field("p_min", 31)[2], equal_nan=True)
    with pytest.raises(ValueError, match="unknown world 'nope'"):
        W.world("nope")
