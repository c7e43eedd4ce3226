"""Run metadata: the actuator under test and the operator, stored in every run file, shown by
`analyze`; an actuator built from a simulated world's truth at its geometry."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from snapbench.mocks import worlds as W
from snapbench.records import runfile
from snapbench.records.actuators import Actuator, MetadataError, parse

CLI = [sys.executable, "-m", "snapbench.cli"]


def run(*args, cwd=None, timeout=600):
    return subprocess.run(CLI + list(args), capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL, cwd=cwd)


def test_the_actuator_spec_reads_geometry_material_batch_and_tags():
    a = parse("id=D5-3 theta=46.3 ts=1.44mm ro=1cm material=PDMS batch=B2 mould=M7")
    assert a == Actuator(id="D5-3", theta_s_deg=46.3, t_s_mm=1.44, r_o_mm=10.0, r_i_mm=2.0,
                         material="pdms", batch="B2", tags={"mould": "M7"})
    assert a.on_chart and a.ts_over_ro == pytest.approx(0.144) and a.G_kpa is None
    assert a.nominal_g_kpa() == 701.0
    b = parse("theta=40deg ts=1200um ro=10mm ri=3mm G=0.26MPa")
    assert b.G_kpa == pytest.approx(260.0) and b.r_i_mm == 3.0 and not b.on_chart
    assert Actuator.from_json(a.to_json()) == a
    assert Actuator.from_json({"id": "x", "theta_s_deg": "junk", "apex": {}}).theta_s_deg is None
    assert not Actuator().known


@pytest.mark.parametrize("spec,needle", [
    ("theta=100", "between 0 and 90"), ("ts=abc", "give a value such as"),
    ("material=steel", "one of pdms, dragon-skin-30"), ("G=-5kPa", "above 0"),
    ("ro=10mm ts=12mm", "must be below its radius"), ("theta", "expected key=value"),
    ("theta=40 theta=41", "given twice"), ("id=a;b", "a name of letters"),
    ("ts=1e999mm", "not a finite number"), ("", "is empty"),
])
def test_bad_actuator_fields(spec, needle):
    with pytest.raises(MetadataError, match=needle):
        parse(spec)


def test_a_run_records_its_actuator_and_operator_and_analyze_shows_them(tmp_path):
    out = tmp_path / "r.h5"
    p = run("run", "pv", "--out", str(out), "--yes", "--cycles", "1", "--actuator",
            "id=D5-3 theta=46.3 ts=1.44mm ro=10mm material=pdms batch=B2", "--operator", "ann")
    assert p.returncode == 0, p.stderr
    r = runfile.read(out)
    assert json.loads(r.attrs["actuator"]) == parse(
        "id=D5-3 theta=46.3 ts=1.44mm ro=10mm material=pdms batch=B2").to_json()
    assert r.attrs["operator"] == "ann"
    sim = json.loads(r.attrs["simulated"])
    assert set(sim) == {"curve", "faults"} and sim["curve"]["p_max"] == 13.29
    p = run("analyze", str(out))
    assert p.stdout.splitlines()[0] == ("actuator D5-3: 46.3°, t_s 1.44 mm, r_o 10 mm, pdms, "
                                        "batch B2; operator ann")
    # without it: unknown, said so
    bare = tmp_path / "bare.h5"
    assert run("run", "pv", "--out", str(bare), "--yes", "--cycles", "1").returncode == 0
    r = runfile.read(bare)
    assert json.loads(r.attrs["actuator"])["id"] == "unknown" and r.attrs["operator"] == "unknown"
    assert "actuator unknown" in run("analyze", str(bare)).stdout


@pytest.mark.parametrize("args,needle", [
    (["--actuator", "theta=95"], "between 0 and 90"),
    (["--actuator", "id=a", "--actuator", "id=b"], "one actuator per run"),
    (["--world", "paper"], "from --actuator's geometry"),
    (["--world", "paper", "--actuator", "theta=46 ts=1.44mm ro=10mm"], "shear modulus"),
    (["--world", "paper", "--actuator", "theta=46 ts=1.44mm ro=10mm ri=3mm material=pdms"],
     "only as the chart's 0.2 ro"),
    (["--world", "paper", "--sim-actuator", "pmax=13kPa pmin=4kPa", "--actuator",
      "theta=46 ts=1.44mm ro=10mm material=pdms"], "not both"),
])
def test_bad_metadata_is_one_line_before_anything_moves(tmp_path, args, needle):
    out = tmp_path / "r.h5"
    p = run("run", "pv", "--out", str(out), "--yes", *args)
    assert p.returncode == 2 and needle in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and not out.exists()


@pytest.mark.parametrize("point", W.PUBLISHED, ids=lambda p: f"{p[0]}-{p[1]}")
def test_in_the_paper_world_a_pv_run_measures_the_published_thresholds(tmp_path, point):
    """`run pv --world paper --actuator "theta=... ts=... ro=10mm material=dragon-skin-30"`
    builds the geometry exactly (no manufacturing scatter) from the world's truth: the
    measured p_max/G and p_min/G are the paper's simulated ones within 0.001 G."""
    theta, ts, p_max, p_min = point
    out = tmp_path / "r.h5"
    p = run("run", "pv", "--out", str(out), "--yes", "--cycles", "2", "--world", "paper",
            "--json", "--actuator",
            f"id=pub theta={theta} ts={ts * 10:.4f}mm ro=10mm material=dragon-skin-30")
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)
    assert res["p_max_kpa"] / 262.0 == pytest.approx(p_max, abs=0.001)
    assert res["p_min_kpa"] / 262.0 == pytest.approx(p_min, abs=0.001)
    sim = json.loads(runfile.read(out).attrs["simulated"])
    assert sim["world"] == "paper" and sim["built"]["G_kpa"] == 262.0


def test_a_file_from_before_keeps_its_simulated_actuator_for_a_resume():
    """Files before the `simulated` attribute kept the curve as `actuator.simulated`."""
    from types import SimpleNamespace

    from snapbench.protocols.runner import _stored_actuator

    keys = {"p_max": 12.0, "p_min": 3.0}
    old = SimpleNamespace(attrs={"actuator": json.dumps({"id": "sim", "simulated": keys})})
    new = SimpleNamespace(attrs={"actuator": "{}", "simulated": json.dumps({"curve": keys})})
    for r in (old, new):
        assert _stored_actuator(r).curve.p_max == pytest.approx(12.0, abs=1e-3)
    assert _stored_actuator(SimpleNamespace(attrs={"actuator": "{}"})) is None
