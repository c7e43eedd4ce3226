"""The run catalog (records/catalog.py, `snapbench runs index | list`, `run ... --catalog`)."""

from __future__ import annotations

import json
import random
import shutil
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

import crash
import fuzz
from snapbench.records import catalog as cat
from snapbench.records import runfile

CLI = [sys.executable, "-m", "snapbench.cli"]
ACT = "id=C1 theta=46.3 ts=1.44mm ro=10mm material=pdms batch=B2"


def run(*args, cwd=None, timeout=600):
    return subprocess.run(CLI + list(args), capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL, cwd=cwd)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """Three finished PV runs of two actuators, run with --catalog."""
    d = tmp_path_factory.mktemp("runs")
    for name, spec in (("a", ACT), ("b", "id=C2 theta=38 ts=1.18mm ro=10mm material=pdms "
                                         "batch=B3"),
                       ("c", "id=C3 theta=30 ts=1.5mm ro=10mm material=dragon-skin-30")):
        p = run("run", "pv", "--out", str(d / f"{name}.h5"), "--yes", "--cycles", "1",
                "--actuator", spec, "--operator", "ann", "--catalog", str(d / "cat.sqlite"))
        assert p.returncode == 0, p.stderr
    return d


def test_a_run_with_catalog_is_listed_with_its_actuator_and_thresholds(folder):
    p = run("runs", "list", "--catalog", str(folder / "cat.sqlite"), "--json")
    assert p.returncode == 0, p.stderr
    rows = {r["actuator_id"]: r for r in json.loads(p.stdout)}
    assert set(rows) == {"C1", "C2", "C3"}
    r = rows["C1"]
    res = runfile.read(folder / "a.h5").analysis
    assert r["state"] == "ok" and r["status"] == "complete" and r["protocol"] == "pv"
    assert (r["theta"], r["ts_mm"], r["ro_mm"], r["material"], r["batch"]) == (
        46.3, 1.44, 10.0, "pdms", "B2")
    assert r["operator"] == "ann" and r["p_max_kpa"] == res["p_max_kpa"]
    assert r["p_min_kpa"] == res["p_min_kpa"] and r["actuator"]["id"] == "C1"
    text = run("runs", "list", "--catalog", str(folder / "cat.sqlite")).stdout
    assert "C1" in text and "46.3° t_s 1.44 r_o 10 pdms batch B2" in text


def test_index_is_idempotent_follows_changes_and_drops_what_is_gone(folder, tmp_path):
    """Indexing the folder into a new catalog reads every file; again, none; a changed file
    is read again; a deleted one is dropped. Deleting the catalog loses nothing: indexing
    again gives the same rows as the runs' own --catalog did."""
    d = tmp_path / "copy"
    shutil.copytree(folder, d, ignore=shutil.ignore_patterns("*.sqlite"))
    c = tmp_path / "new.sqlite"
    p = run("runs", "index", str(d), "--catalog", str(c))
    assert p.returncode == 0 and p.stdout.startswith("3 run files: 3 read, 0 unchanged"), p.stdout
    assert run("runs", "index", str(d), "--catalog", str(c)).stdout.startswith(
        "3 run files: 0 read, 3 unchanged")
    runfile.write_analysis(d / "b.h5", {**runfile.read(d / "b.h5").analysis, "p_max_kpa": 99.0})
    (d / "c.h5").unlink()
    p = run("runs", "index", str(d), "--catalog", str(c))
    assert p.stdout.startswith("2 run files: 1 read, 1 unchanged") and "1 gone" in p.stdout
    con = cat.connect(c)
    rows = {r["actuator_id"]: r for r in cat.select(con)}
    assert set(rows) == {"C1", "C2"} and rows["C2"]["p_max_kpa"] == 99.0
    old = {r["actuator_id"]: r for r in cat.select(cat.connect(folder / "cat.sqlite"))}
    keep = ("protocol", "status", "theta", "ts_mm", "material", "batch", "p_max_kpa")
    assert {k: rows["C1"][k] for k in keep} == {k: old["C1"][k] for k in keep}


def test_damaged_and_junk_files_are_listed_as_damaged_never_a_traceback(folder, tmp_path):
    """200 junk or damaged files (random bytes, copies of a run file truncated, flipped,
    zeroed, spliced): `runs index` finishes, exit 0, and every file is listed; one the
    reader refuses or finds damaged as damaged, with why."""
    rng = random.Random(7)
    seed = (folder / "a.h5").read_bytes()
    d = tmp_path / "junk"
    d.mkdir()
    for k in range(200):
        data = (bytes(rng.randrange(256) for _ in range(rng.randrange(0, 3000))) if k < 60
                else fuzz._damage(seed, rng)[1])
        (d / f"f{k:03d}.h5").write_bytes(data)
    c = tmp_path / "j.sqlite"
    t0 = time.monotonic()
    p = run("runs", "index", str(d), "--catalog", str(c), timeout=900)
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    assert p.stdout.startswith("200 run files: 200 read")
    rows = cat.select(cat.connect(c))
    assert len(rows) == 200
    for r in rows:
        try:
            ok = runfile.read(r["path"]).damage is None
        except runfile.RunFileError:
            ok = False
        assert (r["state"] == "damaged") == (not ok), r
        assert r["state"] != "damaged" or r["problem"]
    assert sum(r["state"] == "damaged" for r in rows) >= 150
    assert time.monotonic() - t0 < 600


def test_two_runs_finishing_at_once_both_land(tmp_path):
    """Two runs writing to one catalog as they end, at the same moment: both rows are there
    and the file is sound; so are 12 writers at once from threads."""
    c = tmp_path / "both.sqlite"
    procs = [subprocess.Popen(CLI + ["run", "pv", "--out", str(tmp_path / f"r{k}.h5"), "--yes",
                                     "--cycles", "1", "--actuator", f"id=R{k}", "--catalog",
                                     str(c)], stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True) for k in range(2)]
    for p in procs:
        assert p.wait(600) == 0, p.stderr.read()
    rows = cat.select(cat.connect(c))
    assert sorted(r["actuator_id"] for r in rows) == ["R0", "R1"]
    from concurrent.futures import ThreadPoolExecutor

    for k in range(12):
        shutil.copy(tmp_path / "r0.h5", tmp_path / f"t{k}.h5")
    with ThreadPoolExecutor(12) as pool:
        list(pool.map(lambda k: cat.index_file(c, tmp_path / f"t{k}.h5"), range(12)))
    con = sqlite3.connect(c)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    assert con.execute("SELECT count(*) FROM runs").fetchone()[0] == 14


def test_a_run_still_being_written_is_unfinished(tmp_path):
    out = tmp_path / "live.h5"
    proc = subprocess.Popen(CLI + ["run", "pv", "--out", str(out), "--yes"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        while proc.poll() is None and (not out.exists() or crash._state(out)[0] < 2000):
            time.sleep(0.005)
        proc.send_signal(signal.SIGSTOP)
        row = cat.index_file(tmp_path / "c.sqlite", out)
        assert (row["state"], row["problem"], row["status"]) == (
            "unfinished", "still being written", "running")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    row = cat.index_file(tmp_path / "c.sqlite", out)
    assert row["state"] == "unfinished" and "not finished" in row["problem"]


def test_where_is_parameterised_sql_with_a_small_grammar(folder):
    sql, params = cat.where_sql("material = pdms and (theta > 40 or batch ~ B3) or id != x")
    assert params == ["pdms", 40.0, "%B3%", "x"]  # every value a parameter, none in the SQL
    assert sql.count("?") == 4 and not any(v in sql for v in ("pdms", "40", "B3", "'x'"))
    assert sql.index("material") < sql.index(" AND ") < sql.index("theta") < sql.index(" OR ")
    con = cat.connect(folder / "cat.sqlite")
    ids = lambda w: sorted(r["actuator_id"] for r in cat.select(con, w))  # noqa: E731
    assert ids("material = pdms and theta > 40") == ["C1"]
    assert ids("material = PDMS") == ["C1", "C2"]
    assert ids("theta < 40 and material = pdms or batch = B2") == ["C1", "C2"]
    assert ids("p_max > 1 and date >= 2000-01-01") == ["C1", "C2", "C3"]
    # a value is a value: no SQL gets in
    assert ids("id = \"x' OR 1=1 --\"") == [] and ids("material = 'pdms; DROP TABLE runs'") == []
    assert len(cat.select(con)) == 3


@pytest.mark.parametrize("where,needle", [
    ("colour = red", "unknown field 'colour'"), ("theta > forty", "takes a number"),
    ("theta >", "expected a value"), ("(theta > 4", "without its ')'"),
    ("theta 4", "expected an operator"), ("theta ~ 4", "for text fields"),
    ("theta > 4 banana", "unexpected 'banana'"),
])
def test_a_bad_where_is_one_line_and_exit_2(folder, where, needle):
    p = run("runs", "list", "--catalog", str(folder / "cat.sqlite"), "--where", where)
    assert p.returncode == 2 and needle in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_a_catalog_that_is_not_one_is_refused(tmp_path):
    f = tmp_path / "x.sqlite"
    f.write_bytes(b"not a database at all" * 50)
    for args in (["runs", "index", str(tmp_path), "--catalog", str(f)],
                 ["runs", "list", "--catalog", str(f)],
                 ["run", "pv", "--out", str(tmp_path / "r.h5"), "--yes", "--catalog", str(f)]):
        p = run(*args)
        assert p.returncode == 2 and "not a snapbench catalog" in p.stderr, p.stderr
        assert len(p.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "r.h5").exists()
    p = run("runs", "list", "--catalog", str(tmp_path / "none.sqlite"))
    assert p.returncode == 2 and "runs index" in p.stderr
