"""Flow-rate sweep (S3.2, Fig. S6) end to end on the simulated rig, through the CLI.

The simulated actuator's rate dependence is ``viscous`` kPa·s/µL: inflation reads higher by
viscous x Q, deflation lower by as much, so the truth is dp_max/dQ = +viscous and
dp_min/dQ = -viscous. The sweep's slopes must recover it within 3 of their own standard
errors (the weighted fit's, widened by the Birge ratio when the rates scatter more than the
cycles' spread says): a 0.3 % chance of a false failure per check if the errors are honest.
"""

import json
import subprocess
import sys

import pytest

from snapbench.records import runfile

CLI = [sys.executable, "-m", "snapbench.cli"]
SMALL = ["--flows", "16,30,50,70,90", "--cycles", "2", "--volume", "600"]


def run(*args, timeout=300):
    return subprocess.run(CLI + list(args), capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


def sweep(tmp_path, viscous: float, name: str):
    out = tmp_path / f"{name}.h5"
    p = run("run", "sweep", "--rig", "sim", *SMALL, "--out", str(out), "--yes", "--json",
            "--sim-actuator", f"pmax=13.29kPa pmin=4.28kPa viscous={viscous}")
    assert p.returncode == 0, p.stderr
    return out, json.loads(p.stdout)


@pytest.mark.parametrize("viscous", [0.0, 0.0003, 0.01])
def test_the_sweep_recovers_the_configured_rate_dependence(tmp_path, viscous):
    out, res = sweep(tmp_path, viscous, "s")
    assert [r["rate_ul_s"] for r in res["flows"]] == [16.0, 30.0, 50.0, 70.0, 90.0]
    for q, sign in (("p_max", 1), ("p_min", -1)):
        b, se = res[f"slope_{q}_kpa_per_ul_s"]
        assert se > 0
        assert abs(b - sign * viscous) <= 3 * se, (q, b, se, viscous)
    for r in res["flows"]:
        assert r["cycles_measured"] == 2
        # the time a rate takes: 2 cycles of 2 x 600 µL at Q, within a step or two
        assert r["duration_s"] == pytest.approx(2 * 1200 / r["rate_ul_s"], rel=0.03)
        assert 0 < r["noise_kpa"] < 1.0
        assert r["p_max_kpa"] == pytest.approx(13.29 + viscous * r["rate_ul_s"], abs=0.05)
    # the same analysis offline, and the figure
    again = run("analyze", str(out), "--json")
    assert again.returncode == 0 and json.loads(again.stdout) == res
    fig = tmp_path / "s6.png"
    p = run("figure", str(out), "--out", str(fig))
    assert p.returncode == 0 and fig.stat().st_size > 10_000


def test_a_sweep_writes_one_run_file_of_its_kind(tmp_path):
    out, res = sweep(tmp_path, 0.0003, "k")
    r = runfile.read(out)
    assert r.attrs["protocol"] == "sweep" and r.status == "complete"
    assert r.parameters["rates_ul_s"] == [16.0, 30.0, 50.0, 70.0, 90.0]
    seg = [e["data"] for e in r.events if e["kind"] == "segment"]
    assert [s["rate_ul_s"] for s in seg] == [16.0, 30.0, 50.0, 70.0, 90.0]
    assert [s["first_cycle"] for s in seg] == [0, 2, 4, 6, 8]
    m = r.measurement()
    assert sorted(set(m["cycle"].tolist())) == list(range(10))
    # each rate zeroed at its start (as its own S3.2 run would be), after the priming's zero
    assert [e["kind"] for e in r.events].count("zero") == 6


def test_a_killed_sweep_resumes_at_its_next_cycle(tmp_path):
    out = tmp_path / "r.h5"
    p = run("run", "sweep", *SMALL, "--out", str(out), "--yes", "--sim-fault", "disconnect@420s")
    assert p.returncode == 1 and "run sweep --resume" not in p.stderr  # a fault: check first
    before = runfile.read(out)
    assert before.status == "aborted" and before.checkpoint.get("phase") == "measure"
    p = run("run", "sweep", "--resume", str(out), "--yes", "--json")
    assert p.returncode == 0, p.stderr
    r = runfile.read(out)
    m = r.measurement()
    assert sorted(set(m["cycle"].tolist())) == list(range(10))
    # no stroke measured twice, the clock rising
    import numpy as np

    assert np.all(np.diff(m["t_s"]) > 0)
    assert all(np.all(np.diff(m["volume_ul"][m["stroke"] == s]) != 0)
               for s in np.unique(m["stroke"]))
    assert len(json.loads(p.stdout)["flows"]) == 5
    # and a finished sweep is not run again
    p = run("run", "sweep", "--resume", str(out), "--yes")
    assert p.returncode == 0 and "nothing to resume" in p.stderr


@pytest.mark.parametrize("flows,needle", [
    ("", "--flows is empty"),
    ("16,abc", "'abc' is not a finite number"),
    ("16,120", "(0, 90]"),
    ("50", "at least two different"),
    ("50,50", "at least two different"),
    ("16,nan", "not a finite number"),
])
def test_bad_flow_lists_are_one_line_and_exit_2(tmp_path, flows, needle):
    p = run("run", "sweep", "--flows", flows, "--out", str(tmp_path / "x.h5"), "--yes")
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and needle in p.stderr
    assert not (tmp_path / "x.h5").exists()


def test_resume_refuses_a_run_of_another_kind(tmp_path):
    out = tmp_path / "pv.h5"
    assert run("run", "pv", "--out", str(out), "--yes", "--cycles", "1",
               "--volume", "600").returncode == 0
    p = run("run", "sweep", "--resume", str(out), "--yes")
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1
    assert "'pv' run file" in p.stderr and "run pv --resume" in p.stderr


def test_the_slopes_weigh_each_rate_by_its_standard_error():
    """One rate measured badly (a spread of 5 kPa over its cycles) and 0.5 kPa off: the slope
    follows the four good rates, as numpy's weighted least squares does; an unweighted fit
    would be pulled five times over by the bad one. The slope's error is the weighted one."""
    import numpy as np

    from snapbench.analysis.conditions import threshold_slopes

    q = np.array([16.0, 30.0, 50.0, 70.0, 90.0])
    p = 13.0 + 0.001 * q + np.array([0.0, 0.002, -0.002, 0.001, 0.5])
    std = np.array([0.01, 0.01, 0.01, 0.01, 5.0])
    rows = [{"rate_ul_s": x, "p_max_kpa": y, "p_max_std_kpa": s, "cycles_measured": 4,
             "p_min_kpa": None} for x, y, s in zip(q, p, std)]
    b, se = threshold_slopes(rows, "rate_ul_s")["p_max"]
    w = np.sqrt(4) / std  # 1 / standard error of each mean
    want = np.polyfit(q, p, 1, w=w)[0]
    assert b == pytest.approx(want, rel=1e-9)
    assert abs(b - 0.001) < 1e-4
    unweighted = np.polyfit(q, p, 1)[0]
    assert abs(unweighted - 0.001) > 3e-3  # what the bad rate does to a fit that ignores it
    xm = np.sum(w**2 * q) / np.sum(w**2)
    se_weighted = 1 / np.sqrt(np.sum(w**2 * (q - xm) ** 2))
    chi2 = np.sum(w**2 * (p - np.polyval(np.polyfit(q, p, 1, w=w), q)) ** 2) / 3
    assert se == pytest.approx(se_weighted * max(1.0, np.sqrt(chi2)), rel=1e-9)
