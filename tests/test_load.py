"""External-load test (S3.3, Fig. S7) end to end on the simulated rig, through the CLI.

The simulated actuator carries eq. 8: p(V, F_y) = p(V) + F_y dy/dV, and its apex height
rises 0.002 mm per µL on both branches, so the truth is dp_max/dF_y = dp_min/dF_y =
2.000 kPa/N. The measured slope must be within 3 of its standard errors of it (the
thresholds' spread over cycles is ~0.002 kPa, over ~1 N of load), and the first-order model
of S5.3, taken from the unloaded curve, must give the truth to 1 %.
"""

import json
import subprocess
import sys

import pytest

from snapbench.records import runfile

CLI = [sys.executable, "-m", "snapbench.cli"]
TRUTH = 2.0  # kPa/N: 1000 x 0.002 mm/µL


def run(*args, timeout=300):
    return subprocess.run(CLI + list(args), capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


def test_the_load_test_recovers_eq_8_and_the_first_order_model(tmp_path):
    out = tmp_path / "load.h5"
    p = run("run", "load", "--rig", "sim", "--masses", "0,20,50,100g", "--cycles", "2",
            "--volume", "600", "--out", str(out), "--yes", "--json")
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)
    loads = res["loads"]
    assert [r["mass_g"] for r in loads] == [0, 20, 50, 100]
    # F_y = m g (120 mm / 120 mm) from the built-in rig's [lever]
    assert [r["f_y_n"] for r in loads] == pytest.approx([0, 0.1962, 0.4905, 0.981], rel=1e-9)
    for key in ("dpmax_dfy_kpa_per_n", "dpmin_dfy_kpa_per_n"):
        b, se = res[key]["measured"]
        assert abs(b - TRUTH) <= 3 * se, (key, b, se)
        assert res[key]["model"] == pytest.approx(TRUTH, rel=0.01)
    p0 = loads[0]["p_max_kpa"]
    for r in loads:
        assert r["p_max_kpa"] == pytest.approx(p0 + TRUTH * r["f_y_n"], abs=0.02)
    r = runfile.read(out)
    assert r.attrs["protocol"] == "load"
    kinds = [e["kind"] for e in r.events]
    # one weight prompt per load, one peg prompt before every cycle (S3.3 steps 8 and 10)
    prompts = [e["data"]["key"] for e in r.events if e["kind"] == "prompt"]
    assert prompts.count("weight") == 4 and prompts.count("peg") == 8
    assert kinds.count("segment") == 4
    # the transducer zeroed on the unloaded actuator before each load (after the priming's)
    assert prompts.count("unload") == 3 and kinds.count("zero") == 1 + 4
    again = run("analyze", str(out), "--json")
    assert again.returncode == 0 and json.loads(again.stdout) == res
    fig = tmp_path / "s7.svg"
    assert run("figure", str(out), "--out", str(fig)).returncode == 0 and fig.stat().st_size > 5000


@pytest.mark.parametrize("masses,needle", [
    ("", "--masses is empty"),
    ("0,-20g", "is negative"),
    ("0,20lb", "is not a mass"),
    ("0,x", "is not a mass"),
])
def test_bad_masses_are_one_line_and_exit_2(tmp_path, masses, needle):
    p = run("run", "load", "--masses", masses, "--out", str(tmp_path / "x.h5"), "--yes")
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and needle in p.stderr


def test_an_answer_file_must_answer_the_load_prompts(tmp_path):
    ans = tmp_path / "a.toml"
    ans.write_text("assemble = true\ndegas = true\nreservoir = true\n'close-reservoir' = true\n")
    p = run("run", "load", "--answers", str(ans), "--out", str(tmp_path / "x.h5"))
    assert p.returncode == 2 and "'weight'" in p.stderr
    assert not (tmp_path / "x.h5").exists()


def test_unequal_lever_arms_scale_the_force(tmp_path):
    """F_y = m g weight_arm / peg_arm: a 100 g weight on a 200 mm arm presses a peg on a
    100 mm arm with 2 m g; the run file records that force for each mass."""
    from snapbench.instruments.config import LeverConfig

    assert LeverConfig(200.0, 100.0, 9.81).force_n(100.0) == pytest.approx(0.1 * 9.81 * 2)
    assert LeverConfig(100.0, 200.0, 9.81).force_n(100.0) == pytest.approx(0.1 * 9.81 / 2)
    rig = tmp_path / "rig.toml"
    rig.write_text('[arduino]\nport = "sim"\n[lever]\nweight_arm_mm = 200.0\n'
                   'peg_arm_mm = 100.0\n')
    out = tmp_path / "load.h5"
    p = run("run", "load", "--rig", str(rig), "--masses", "0,50g", "--cycles", "1",
            "--volume", "600", "--out", str(out), "--yes", "--json")
    assert p.returncode == 0, p.stderr
    assert runfile.read(out).parameters["forces_n"] == pytest.approx([0.0, 0.05 * 9.81 * 2])
    assert [r["f_y_n"] for r in json.loads(p.stdout)["loads"]] == pytest.approx(
        [0.0, 0.05 * 9.81 * 2])
