"""Protocols from outside (docs/protocols.md): the creep example, installed from
examples/creep_protocol/ only (into its own folder, seen through PYTHONPATH: nothing else in
the environment changes), runs like a built-in protocol: `run creep`, its generated options,
analyze, figure, a SIGKILL in its hold and a resume. Uninstalled, the suite has no trace of
it; a plugin that fails to import costs one warning line."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from snapbench.records import runfile

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "snapbench.cli"]
TRUTH = "pmax=13.3kPa pmin=4.3kPa relax=0.05 relax_tau=60s"


@pytest.fixture(scope="module")
def plugin_env(tmp_path_factory):
    site = tmp_path_factory.mktemp("site")
    p = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                        "--target", str(site),
                        str(ROOT / "examples" / "creep_protocol")],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    return {**os.environ, "PYTHONPATH": str(site), "MPLBACKEND": "Agg"}


def cli(*args, env=None, cwd=None, timeout=600):
    return subprocess.run(CLI + [str(a) for a in args], capture_output=True, text=True,
                          env=env, cwd=cwd, timeout=timeout)


def test_the_plugin_is_a_run_command_with_generated_options_and_no_trace_without_it(
        plugin_env):
    with_it = cli("run", "--help", env=plugin_env)
    assert with_it.returncode == 0 and "creep" in with_it.stdout and "plugin" in with_it.stdout
    help_ = cli("run", "creep", "--help", env=plugin_env).stdout
    for opt in ("--volume-ul", "--hold-s", "--checkpoint-s", "--resume", "--live", "--out"):
        assert opt in help_
    without = cli("run", "--help")
    assert "creep" not in without.stdout and not without.stderr


def test_the_relaxation_example_recovers_the_time_constant(plugin_env, tmp_path):
    out = tmp_path / "creep.h5"
    r = cli("run", "creep", "--rig", "sim", "--out", out, "--yes", "--json",
            "--sim-actuator", TRUTH, env=plugin_env)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["tau_s"] == pytest.approx(60.0, rel=0.05)  # the acceptance: within 5 %
    assert 0.03 < res["relaxed_fraction"] < 0.05  # the fill itself relaxes a little
    a = cli("analyze", out, "--json", env=plugin_env)
    assert a.returncode == 0 and json.loads(a.stdout)["tau_s"] == pytest.approx(res["tau_s"])
    f = cli("figure", out, "--out", tmp_path / "creep.png", env=plugin_env)
    assert f.returncode == 0, f.stderr
    assert (tmp_path / "creep.png").stat().st_size > 20_000
    # the plugin not installed: one line naming it, exit 2
    u = cli("analyze", out)
    assert u.returncode == 2 and len(u.stderr.strip().splitlines()) == 1
    assert "'creep'" in u.stderr and "plugin" in u.stderr and "Traceback" not in u.stderr


def test_bad_plugin_options_are_one_line(plugin_env, tmp_path):
    r = cli("run", "creep", "--out", tmp_path / "x.h5", "--yes", "--hold-s", "-5",
            env=plugin_env)
    assert r.returncode == 2 and "hold_s" in r.stderr and len(r.stderr.splitlines()) == 1
    assert not (tmp_path / "x.h5").exists()


def test_a_plugin_that_fails_to_import_costs_one_warning_line(tmp_path):
    site = tmp_path / "site"
    (site / "broken_plugin").mkdir(parents=True)
    (site / "broken_plugin" / "__init__.py").write_text("raise ImportError('no numpy 3')\n")
    dist = site / "broken_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[snapbench.protocols]\nbroken = broken_plugin\n")
    env = {**os.environ, "PYTHONPATH": str(site)}
    r = cli("run", "--help", env=env)
    assert r.returncode == 0 and "pv" in r.stdout
    assert r.stderr.strip().count("\n") == 0 and "broken" in r.stderr and "warning" in r.stderr
    r = cli("design", "query", "--theta", "46", "--ts-ratio", "0.144", "--json", env=env)
    assert r.returncode == 0 and "p_max_over_g" in r.stdout


def _stopped_read(proc, path):
    """The run file as it stands, read while its writer is stopped (SIGSTOP)."""
    os.kill(proc.pid, signal.SIGSTOP)
    try:
        return runfile.read(path)
    except runfile.RunFileError:
        return None
    finally:
        os.kill(proc.pid, signal.SIGCONT)


def test_a_sigkill_in_the_hold_then_resume_loses_and_doubles_no_sample(plugin_env, tmp_path):
    out = tmp_path / "kill.h5"
    args = ["run", "creep", "--rig", "sim", "--out", out, "--yes", "--hold-s", "1200",
            "--checkpoint-s", "5", "--sim-actuator", TRUTH]
    proc = subprocess.Popen(CLI + [str(a) for a in args], env=plugin_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    rng = np.random.default_rng(int(os.environ.get("SNAPBENCH_KILL_SEED", time.time_ns())))
    want = int(rng.integers(3_000, 30_000))  # somewhere in the hold: 60 s to 600 s of it
    before = None
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        run = _stopped_read(proc, out)
        if run is not None and int(np.sum(run.samples["phase"] == 2)) >= want:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
            break
        time.sleep(0.02)
    assert proc.returncode == -signal.SIGKILL, "the run ended before the kill"
    before = runfile.read(out)
    sealed = before.trust["sealed_samples"]
    assert before.status == "running" and before.checkpoint["phase"] == "hold"
    kept = {k: v[:sealed].copy() for k, v in before.samples.items()}

    r = cli("run", "creep", "--resume", out, "--yes", "--json", env=plugin_env)
    assert r.returncode == 0, r.stderr
    after = runfile.read(out)
    assert after.status == "resumed" and after.damage is None
    s = after.samples
    for k in ("t_s", "p_kpa", "phase", "cycle"):  # every sealed row as it was
        assert np.array_equal(s[k][:sealed], kept[k], equal_nan=True), k
    live = s["superseded"] == 0
    assert np.all(s["superseded"][:sealed] == 0)
    assert np.all(np.diff(s["t_s"][live]) > 0)  # the clock runs on: nothing twice
    hold = live & (s["phase"] == 2)
    t = s["t_s"][hold]
    t0 = [e["t_s"] for e in after.events if e["kind"] == "hold"][0]
    assert t[-1] == pytest.approx(t0 + 1200, abs=0.1)  # the hold went to its end
    gaps = np.diff(t)
    # one gap, the kill's: the superseded tail (at most a checkpoint) and the restart
    assert np.sum(gaps > 0.05) == 1
    # 50 rows a second everywhere else: none lost
    assert np.sum(hold) == pytest.approx((t[-1] - t[0] - gaps.max()) * 50, abs=3)
    res = json.loads(r.stdout.strip().splitlines()[-1])
    # the actuator kept relaxing while the rig was down: the same exponential throughout
    assert res["tau_s"] == pytest.approx(60.0, rel=0.05)
