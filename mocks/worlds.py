"""Simulated worlds: what a simulated actuator of a given geometry really does.

The design chain trusts the selection chart, and the chart trusts the shell model. To test a
chain that corrects the chart from measured actuators, the simulated rig needs a truth that
is not the chart. A world is that truth: p_max/G and p_min/G at any (theta_s, t_s/r_o),
used only by the simulated rig to build actuators (the chart's volumes and initial slope are
kept: the model's linear stiffness and snap volumes are not what is in doubt). Every world is
a fixed, documented function, and none is drawn from the calibrator's kernel (a Gaussian
process with a Matérn kernel, design/calibration.py): a world it could represent exactly
would flatter it.

* ``chart``: the chart itself (the default; the model is right).
* ``paper``: the chart's p_max, scaled by a smooth factor (a plane through the four published
  points' ratios, bent by a thin-plate spline to pass through each), so that p_max/G is the
  paper's simulated value at each; p_min/G a smooth field through the published values,
  zero on the paper's bistability boundary theta_s^2 r_o/t_s = 7.1 (theta_s in radians),
  positive inside it and negative beyond:
  ``A (t_s/r_o)^M (7.1 - lambda)``, lambda = theta_s^2 r_o/t_s, with A and M through the
  two monostable published points; where that nears p_max its ratio to p_max saturates
  below 0.9 (a hysteresis that shrinks, never inverts), and a negative value is bent towards
  -0.003, the paper's lowest p_min/G, so that the field stays inside the paper's span.
* ``paper-sharp``: the same p_max and the same values at the published points, but p_min/G
  rises steeply just inside the boundary, ``A2 (t_s/r_o)^M2 tanh((x - 0.15) / 0.25)`` for
  x = 7.1 - lambda above 0.15, zero between 0 and 0.15, a shallow line below 0: a change a
  smooth kernel does not expect.

Values at the published points, and the spans over the chart: docs/calibration.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# (theta_s deg, t_s/r_o, p_max/G, p_min/G): the paper's simulated values (main text, S4, S6)
PUBLISHED = ((46.0, 0.144, 0.0507, 0.0163), (37.8, 0.118, 0.024, 0.012),
             (39.7, 0.066, 0.0090, 0.0), (50.5, 0.111, 0.0356, 0.0))
BOUNDARY = 7.1  # theta_s^2 r_o / t_s above which the paper's shells are bistable
RATIO_KNEE, RATIO_CAP = 0.6, 0.9  # p_min/p_max: followed up to the knee, never past the cap
DEEPEST = -0.003  # the paper's lowest p_min/G over its domain: bistable shells approach it
SHARP_OFFSET, SHARP_WIDTH = 0.15, 0.25  # paper-sharp: where p_min rises, and how fast
WORLDS = ("chart", "paper", "paper-sharp")


def _lam(theta_deg, ts_over_ro):
    return np.radians(np.asarray(theta_deg, float)) ** 2 / np.asarray(ts_over_ro, float)


def _power_law(points) -> tuple[float, float]:
    """(A, M) of A (t_s/r_o)^M through two (t_s/r_o, value) points."""
    (s1, y1), (s2, y2) = points
    m = math.log(y1 / y2) / math.log(s1 / s2)
    return y1 / s1 ** m, m


# the smooth p_min: A t^M (7.1 - lambda) through the two monostable published points
_MONO = [(s, y / (BOUNDARY - float(_lam(t, s)))) for t, s, _, y in PUBLISHED[:2]]
A_SMOOTH, M_SMOOTH = _power_law(_MONO)


def _sharp_step(x):
    return np.where(x > SHARP_OFFSET, np.tanh((x - SHARP_OFFSET) / SHARP_WIDTH), 0.0)


_STEP = [(s, y / float(_sharp_step(BOUNDARY - _lam(t, s)))) for t, s, _, y in PUBLISHED[:2]]
A_SHARP, M_SHARP = _power_law(_STEP)
# below the boundary, a shallow line that meets the smooth field at the bistable published
# point (the same "≈ 0" there)
_t3, _s3 = PUBLISHED[2][:2]
SHARP_BISTABLE = (A_SMOOTH * _s3 ** M_SMOOTH) / (A_SHARP * _s3 ** M_SHARP)


def p_min_smooth(theta_deg, ts_over_ro):
    """The ``paper`` world's p_min/G before saturation."""
    s = np.asarray(ts_over_ro, float)
    return A_SMOOTH * s ** M_SMOOTH * (BOUNDARY - _lam(theta_deg, s))


def p_min_sharp(theta_deg, ts_over_ro):
    """The ``paper-sharp`` world's p_min/G before saturation."""
    s = np.asarray(ts_over_ro, float)
    x = BOUNDARY - _lam(theta_deg, s)
    return A_SHARP * s ** M_SHARP * np.where(x > 0, _sharp_step(x), SHARP_BISTABLE * x)


def saturate(p_min, p_max):
    """p_min where the field nears p_max or goes deep: the ratio p_min/p_max followed up to
    RATIO_KNEE, then bent smoothly (C1) towards RATIO_CAP, which it never reaches; a negative
    p_min/G followed near zero and bent towards DEEPEST, the paper's lowest."""
    p_min, p_max = np.asarray(p_min, float), np.asarray(p_max, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = p_min / p_max
    span = RATIO_CAP - RATIO_KNEE
    bent = RATIO_KNEE + span * np.tanh((r - RATIO_KNEE) / span)
    out = np.where(r > RATIO_KNEE, bent * p_max, p_min)
    return np.where(out < 0, DEEPEST * np.tanh(out / DEEPEST), out)


@dataclass(frozen=True)
class World:
    """One truth of the simulated rig. ``thresholds(chart, theta, ts)``: true (p_max/G,
    p_min/G) at the geometries (arrays), NaN where the chart has no region."""

    name: str

    def thresholds(self, chart, theta_deg, ts_over_ro):
        theta = np.asarray(theta_deg, float)
        ts = np.asarray(ts_over_ro, float)
        p_max = np.asarray(chart.value("p_max", theta, ts), float)
        p_min = np.asarray(chart.value("p_min", theta, ts), float)
        if self.name == "chart":
            return p_max, p_min
        p_max = p_max * _factor(chart)(theta, ts)
        field = p_min_smooth(theta, ts) if self.name == "paper" else p_min_sharp(theta, ts)
        return p_max, np.where(np.isfinite(p_min), saturate(field, p_max), np.nan)

    def truth(self, chart) -> "Truth":
        """The world as a chart that builds read their thresholds from
        (:func:`..design.closedloop.build`)."""
        return Truth(self, chart)


class Truth:
    """A world seen as a chart: its p_max and p_min (and their ratio), every other quantity
    the chart's. Only the simulated rig's builds read it."""

    def __init__(self, world: World, chart):
        self.world, self.chart = world, chart

    def value(self, name: str, theta_deg, ts_over_ro):
        if name in ("p_max", "p_min", "p_ratio"):
            p_max, p_min = self.world.thresholds(self.chart, theta_deg, ts_over_ro)
            return {"p_max": p_max, "p_min": p_min}.get(name, p_min / p_max)
        return self.chart.value(name, theta_deg, ts_over_ro)


_FACTORS: dict = {}


def _factor(chart):
    """p_max's factor over the plane: a plane through the ratios published / chart at the four
    published points, bent by a thin-plate spline to pass through each (normalised axes)."""
    key = id(chart)
    if key not in _FACTORS:
        from scipy.interpolate import RBFInterpolator

        uv, ratio = [], []
        for t, s, p_max, _ in PUBLISHED:
            uv.append(chart.normalise(t, s))
            ratio.append(p_max / float(chart.value("p_max", t, s)))
        rbf = RBFInterpolator(np.array(uv, float), np.array(ratio), kernel="thin_plate_spline",
                              degree=1)

        def f(theta, ts):
            u, v = chart.normalise(theta, ts)
            pts = np.column_stack([np.ravel(u), np.ravel(v)])
            return rbf(pts).reshape(np.shape(u))

        _FACTORS[key] = (chart, f)  # the chart is kept so that its id stays unique
    return _FACTORS[key][1]


def world(name: str) -> World:
    if name not in WORLDS:
        from .physics import PhysicsError

        raise PhysicsError(f"unknown world {name!r}: one of {', '.join(WORLDS)}")
    return World(name)


def curve_keys(chart, theta_deg: float, ts_over_ro: float, ro_mm: float, p_max_kpa: float,
               p_min_kpa: float, g_kpa: float | None = None) -> dict:
    """The simulated PV curve of an actuator with these true thresholds (kPa) at this
    geometry: the isochoric snap volumes and the volumes at p_max and p_min the chart gives
    (µL), and with ``g_kpa`` (its true G) the initial slope G/r_o^3 times the chart's; the path
    between them is :func:`.physics.synthetic_curve`'s S-curve, so that only what the chart
    knows is taken from it. Returns that function's keyword arguments."""
    ro3 = ro_mm ** 3  # mm^3 = µL
    q = {k: float(chart.value(k, theta_deg, ts_over_ro)) * ro3
         for k in ("dv", "dv_min", "v_pmax", "v_pmin")}
    up = q["dv"]
    down = q["dv_min"] if 0 < q["dv_min"] < 0.9 * up else 0.6 * up
    # where the chart's volumes break the S-curve's order (a shell whose p_min lies past its
    # inflation snap), keep them inside it: the thresholds are what a performance uses
    v_pmin = min(max(q["v_pmin"], down + 0.2 * (up - down)), up - 0.2 * (up - down))
    v_pmax = min(q["v_pmax"], 0.9 * up)
    # past the snap the everted shell stiffens back to p_max by twice the snap volume: the
    # scale of Fig. 2A's, whatever the actuator's size
    p_after = p_min_kpa + 0.45 * (p_max_kpa * (up / v_pmax) * math.exp(1 - up / v_pmax)
                                  - p_min_kpa)
    keys = {k: float(v) for k, v in dict(
        p_max=p_max_kpa, p_min=p_min_kpa, v_pmax=v_pmax, v_up=up, v_pmin=v_pmin, v_down=down,
        v_end=2.5 * up, slope_up=max(p_max_kpa - p_after, 0.0) / up).items()}
    if g_kpa is not None and "slope0" in chart.quantities:
        keys["slope0"] = float(chart.value("slope0", theta_deg, ts_over_ro)) * g_kpa / ro3
    return keys
