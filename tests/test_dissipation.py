"""S5.2 dissipation-peak method on synthetic ALLVD histories with known snaps."""

import numpy as np
import pytest

from snapbench.analysis.dissipation import dissipation_snaps


def history(peaks, n=2000, qs=1e-4, seed=0):
    """Volume 0..1000 µL at constant rate; ALLVD = quasi-static level + Gaussian rate bumps."""
    v = np.linspace(0, 1000, n)
    t = np.linspace(0, 120, n)
    rate = np.full(n, qs)
    for centre, width, height in peaks:
        rate += height * np.exp(-0.5 * ((v - centre) / width) ** 2)
    rate += np.random.default_rng(seed).uniform(0, qs * 0.2, n)
    allvd = np.concatenate([[0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))])
    p = 10 * np.sin(np.pi * v / 1000)  # pressure extremum at 500 µL bounds the quasi-static part
    return v, t, allvd, p


def test_single_snap_start_volume():
    v, t, e, p = history([(620, 4, 0.05)])
    snaps = dissipation_snaps(v, e, t=t, p=p, p_extreme_index=300)
    assert len(snaps) == 1
    s = snaps[0]
    assert 600 < s.v_start_ul < 620 < s.v_end_ul < 640


def test_two_separated_snaps_and_a_small_artefact():
    v, t, e, p = history([(620, 4, 0.05), (800, 4, 0.04), (900, 0.5, 0.02)])
    snaps = dissipation_snaps(v, e, t=t, p=p, p_extreme_index=300)
    starts = [s.v_start_ul for s in snaps]
    assert len(snaps) == 2  # the short-lived peak at 900 µL dissipates < 1/10 of the largest
    assert starts[0] == pytest.approx(610, abs=10) and starts[1] == pytest.approx(790, abs=10)


def test_peaks_without_a_dwell_are_one_snap():
    v, t, e, p = history([(620, 4, 0.05), (632, 4, 0.03)])
    snaps = dissipation_snaps(v, e, t=t, p=p, p_extreme_index=300)
    assert len(snaps) == 1


def test_reversible_fast_motion_is_not_a_snap():
    v, t, e, p = history([(620, 40, 0.0005)])  # only 5x the quasi-static rate
    assert dissipation_snaps(v, e, t=t, p=p, p_extreme_index=300) == []


def test_simulation_json_uses_the_dissipation_method(tmp_path):
    import json
    import subprocess
    import sys

    from snapbench.mocks.physics import ActuatorModel, synthetic_curve

    a = ActuatorModel(synthetic_curve(13.29, 4.28), mullins=0, viscous_kpa_s_per_ul=0)
    up = np.linspace(0, 800, 400)
    v = np.concatenate([up, up[::-1]])
    p, _ = a.respond_volume(v, np.zeros(v.size))
    # dissipation bumps 10 samples (20 µL) after the pressure jumps at 520 / 300 µL, so the
    # result shows which method was used
    half = v.size // 2
    k_up = int(np.argmax(v[:half] > 520)) + 10
    k_dn = half + int(np.argmax(v[half:] < 300)) + 10
    i = np.arange(v.size)
    rate = 1e-5 + 0.05 * np.exp(-0.5 * ((i - k_up) / 2.0) ** 2) \
        + 0.05 * np.exp(-0.5 * ((i - k_dn) / 2.0) ** 2)
    allvd = np.cumsum(rate)
    h = v.size // 2
    d = {"params": {}, "p": {"infl": p[:h].tolist(), "defl": p[h:].tolist()},
         "v": {"infl": v[:h].tolist(), "defl": v[h:].tolist()},
         "ALLVD": {"infl": allvd[:h].tolist(), "defl": allvd[h:].tolist()}}
    f = tmp_path / "sim.json"
    f.write_text(json.dumps(d))
    out = subprocess.run([sys.executable, "-m", "snapbench.cli", "analyze", str(f), "--json"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout)
    # S5.2: the snap starts where the rate falls below 10x the quasi-static level, 7 samples
    # before each peak here (0.05 exp(-d^2/8) < 1e-4); the pressure jumps are 10 samples earlier
    assert r["isochoric"]["v_inflation_ul"] == pytest.approx(v[k_up - 7], abs=2.5)
    assert r["isochoric"]["v_deflation_ul"] == pytest.approx(v[k_dn - 7], abs=2.5)
    assert abs(r["isochoric"]["v_inflation_ul"] - 520) > 4
    assert r["p_max_kpa"] == pytest.approx(13.29, rel=0.003)
