"""Physics of the simulated rig: PV branches, snaps, softening, rate, load, air, drift."""

import numpy as np
import pytest

from snapbench.mocks.physics import (ActuatorModel, PhysicsError, PVCurve, SupplyLine,
                                      air_compliance_volume, synthetic_curve)
from snapbench.mocks.rig import parse_actuator_spec


def sweep(v_max=800.0, n=1601):
    up = np.linspace(0, v_max, n)
    return np.concatenate([up, up[::-1]])


def test_isobaric_and_isochoric_thresholds_of_the_synthetic_curve():
    c = synthetic_curve(13.29, 4.28, v_up=520, v_down=300)
    assert c.p_max == pytest.approx(13.29, rel=1e-4)
    assert c.p_min == pytest.approx(4.28, rel=1e-3)
    assert c.snap_volumes() == [(520.0, 300.0)]


def test_volume_control_jumps_at_constant_volume():
    a = ActuatorModel(synthetic_curve(13.29, 4.28), mullins=0, viscous_kpa_s_per_ul=0)
    v = sweep()
    p, y = a.respond_volume(v, np.zeros(v.size))
    half = v.size // 2
    dp_up = np.diff(p[:half])
    k = int(np.argmin(dp_up))
    assert v[k] == pytest.approx(520, abs=1)  # ▶ drop on inflation at 520 µL
    assert dp_up[k] < -3
    dp_dn = np.diff(p[half:])
    j = int(np.argmax(dp_dn))
    assert v[half + j] == pytest.approx(300, abs=1)  # ◀ rise on deflation at 300 µL
    assert y[half - 1] - y[0] > 5  # the apex stroke
    assert a.cycles == 1


def test_several_snaps():
    c = synthetic_curve(13.29, 4.28, folds=3)
    assert c.n_branches == 4
    a = ActuatorModel(c, mullins=0, viscous_kpa_s_per_ul=0)
    v = sweep(900)
    p, _ = a.respond_volume(v, np.zeros(v.size))
    half = v.size // 2
    drops = np.flatnonzero(np.diff(p[:half]) < -0.5)
    assert drops.size == 3  # three isochoric snaps on inflation


def test_mullins_softening_decays_with_cycles():
    a = ActuatorModel(synthetic_curve(13.29, 4.28), mullins=0.1, mullins_cycles=1.0,
                      viscous_kpa_s_per_ul=0)
    peaks = []
    for _ in range(6):
        v = sweep()
        p, _ = a.respond_volume(v, np.zeros(v.size))
        peaks.append(p[: v.size // 4].max())
    d = np.diff(peaks)
    assert np.all(d < 0) and abs(d[-1]) < abs(d[0]) / 10
    assert peaks[-1] == pytest.approx(13.29, rel=0.005)


def test_rate_dependence_small_and_signed():
    a = ActuatorModel(synthetic_curve(13.29, 4.28), mullins=0, viscous_kpa_s_per_ul=0.002)
    v = np.array([200.0])
    p_in, _ = a.respond_volume(v, np.array([90.0]))
    p_out, _ = a.respond_volume(v, np.array([-90.0]))
    assert 0 < p_in[0] - p_out[0] < 0.5


def test_apex_load_follows_eq8():
    c = synthetic_curve(13.29, 4.28)
    free = ActuatorModel(c, mullins=0, viscous_kpa_s_per_ul=0)
    loaded = ActuatorModel(c, mullins=0, viscous_kpa_s_per_ul=0, load_n=0.5)
    v = np.array([100.0])
    p0, _ = free.respond_volume(v, np.zeros(1))
    p1, _ = loaded.respond_volume(v, np.zeros(1))
    assert p1[0] - p0[0] == pytest.approx(1000 * 0.5 * 0.002, rel=1e-6)  # F dy/dV, 1 N mm/µL = 1 MPa
    assert loaded.thresholds()[0] > free.thresholds()[0]


def test_fatigue_drift():
    a = ActuatorModel(synthetic_curve(13.29, 4.28), mullins=0, drift_per_cycle=1e-6)
    a.cycles = 50_000
    assert a.thresholds()[0] == pytest.approx(13.29 * 1.05, rel=1e-4)


def test_pressure_control_is_a_hysteron():
    a = ActuatorModel(synthetic_curve(10.0, 3.0), mullins=0)
    p = np.array([0, 5, 11, 5, 2, 5, 11])
    ext = a.respond_pressure(p.astype(float))
    assert ext.tolist() == [False, False, True, True, False, False, True]
    assert a.cycles == 2


def test_trapped_air_takes_volume():
    assert air_compliance_volume(np.array([0.0]), 50.0)[0] == 0
    dv = air_compliance_volume(np.array([13.29]), 50.0)[0]
    assert dv == pytest.approx(50 * (1 - 101.325 / 114.615), rel=1e-9)


def test_supply_line_lag_and_slew():
    line = SupplyLine(tau_s=0.05, slew_kpa_s=100.0, max_kpa=200)
    line.setpoint = 30.0
    p = line.run(np.array([0.01, 0.1, 1.0]), 0.0)
    assert p[0] <= 1.0 + 1e-9  # slew-limited: 100 kPa/s
    assert p[-1] == pytest.approx(30.0, abs=1e-3)
    line.stuck = True
    line.setpoint = 0.0
    assert line.run(np.array([2.0]), 1.0)[0] == pytest.approx(30.0, abs=1e-3)


def test_tabulated_curve_and_bad_curves():
    v = [0, 1, 2, 1.5, 1, 3]
    p = [0, 1, 0.5, 0.4, 0.3, 2]
    c = PVCurve(v, p, [0] * 6)
    assert c.n_branches == 2 and c.snap_volumes() == [(2.0, 1.0)]
    with pytest.raises(PhysicsError):
        PVCurve([0, -1, -2], [0, 1, 2], [0, 0, 0])
    with pytest.raises(PhysicsError):
        PVCurve([0, 1, np.nan], [0, 1, 2], [0, 0, 0])
    with pytest.raises(PhysicsError):
        synthetic_curve(4.0, 5.0)


def test_actuator_spec_parsing():
    assert parse_actuator_spec("pmax=13.29kPa pmin=4.28kPa") == {"p_max": 13.29, "p_min": 4.28}
    d = parse_actuator_spec("pmax=0.1329bar pmin=4280Pa vup=0.52mL folds=2")
    assert d["p_max"] == pytest.approx(13.29) and d["p_min"] == pytest.approx(4.28)
    assert d["v_up"] == pytest.approx(520) and d["folds"] == 2
    for bad in ("pmax=13 pmin", "pmax=13.29psi pmin=4", "pmin=4kPa", "volume=3uL pmax=1 pmin=0"):
        with pytest.raises(PhysicsError):
            parse_actuator_spec(bad)
