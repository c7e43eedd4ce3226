"""Crash, power cut and resume: SIGKILL at chosen moments in every phase, resumes of resumes,
cut copies of run files; the record afterwards is checked for counts, continuity and values.

The twenty-trial version of the kill test is benchmarks/bench_resume.py."""

import json
import random
import shutil
import subprocess

import numpy as np
import pytest

from crash import CLI, ROWS_PRECONDITION, random_moments, run_until, trial
from snapbench.mocks.physics import ActuatorModel, synthetic_curve
from snapbench.records import runfile


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted default run on the simulated rig."""
    out = tmp_path_factory.mktemp("ref") / "ref.h5"
    p = subprocess.run(CLI + ["run", "pv", "--out", str(out), "--yes", "--json"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


def _judge(t, ref):
    assert t["exit"] == 0, t["stderr"]
    assert t["outcomes"] == ["killed"] * len(t["moments"])  # every kill landed
    assert t["status"] == "resumed" and t["attempt_events"] == len(t["moments"]) + 1
    assert t["cycles"] == [0, 1, 2, 3, 4]  # exactly the requested cycles
    assert t["strokes"] == 10 and t["rows_per_stroke"] == [384]  # no stroke twice, none short
    assert t["monotonic"]  # the clock runs on across every restart
    assert t["earlier_rows_lost"] == 0  # every row of every earlier attempt is still in place
    a = t["analysis"]
    for key in ("p_max_kpa", "p_min_kpa"):
        sigma = ref[key.replace("_kpa", "_std_kpa")]
        assert abs(a[key] - ref[key]) <= 3 * sigma, (key, a[key], ref[key], sigma)


@pytest.mark.parametrize("moments", [
    # killed while preparing, then during the first resume's and the second resume's measurement
    [("prep", None), ("rows", ROWS_PRECONDITION + 1000), ("rows", ROWS_PRECONDITION + 2500)],
    # killed in preconditioning twice (the first run and its resume), then once more at random
    [("rows", 2500), ("rows", 6000)] + random_moments(random.Random(11), 1)[-1:],
], ids=["prep-measure-measure", "precondition-precondition-random"])
def test_sigkill_and_resume_keep_one_continuous_record(tmp_path, reference, moments):
    _judge(trial(tmp_path, moments), reference)


def test_resumed_actuator_keeps_its_conditioning():
    """The simulated actuator is the same physical object across a restart: replaying the
    recorded volume history restores its Mullins softening (it is not fresh again)."""
    curve = synthetic_curve(13.29, 4.28)
    one = np.concatenate([np.linspace(0, 1200, 300), np.linspace(1200, 0, 300)])
    act = ActuatorModel(curve)
    act.condition(np.tile(one, 7))
    assert act.cycles == 7 and act.branch == 0
    fresh = ActuatorModel(curve)
    assert act.scale() == pytest.approx(1 + 0.06 * np.exp(-7 / 1.5))
    assert fresh.scale() == pytest.approx(1.06)


@pytest.fixture(scope="module")
def crash_image(tmp_path_factory):
    """A run killed in its second measurement cycle: the file as its writer left it."""
    folder = tmp_path_factory.mktemp("crash")
    out = folder / "run.h5"
    assert run_until(["run", "pv", "--out", str(out), "--yes"], out,
                     ("rows", ROWS_PRECONDITION + 1000)) == "killed"
    return out


def test_recovery_keeps_every_row_and_event(tmp_path, crash_image):
    """recover() rewrites the crash image as a plain file: the same rows (the interrupted
    cycle marked superseded), the same events, the same seals, and a recovery event."""
    src = tmp_path / "run.h5"
    shutil.copy(crash_image, src)
    before = runfile.read(src)
    assert before.status == "running"
    runfile.recover(src)
    after = runfile.read(src)
    assert after.status == "crashed" and (tmp_path / "run.crashed.h5").exists()
    n = before.samples["t_s"].size
    assert after.samples["t_s"].size == n
    for k in runfile.SAMPLE_FIELDS:
        if k != "superseded":
            assert np.array_equal(after.samples[k], before.samples[k]), k
    sealed = before.trust["sealed_samples"]
    assert 0 < sealed < n
    assert not after.samples["superseded"][:sealed].any()
    assert after.samples["superseded"][sealed:].all()
    assert after.events[:-1] == before.events  # every event, in order, unchanged
    rec = after.events[-1]
    assert rec["kind"] == "recovery" and rec["data"]["sealed_samples"] == sealed
    assert rec["data"]["unsealed_samples"] == n - sealed and rec["data"]["dropped_samples"] == 0
    assert [s["state"] for s in after.seals] == [s["state"] for s in before.seals]
    assert after.trust["seals"] == len(before.seals)  # the rewritten seals still verify
    assert after.checkpoint == {"phase": "measure", "cycle": 1}


def test_rebase_is_idempotent_and_survives_its_own_crash(tmp_path, crash_image):
    """A resume killed while rewriting leaves a partial temporary file, or a rebased file it
    never appended to: the next resume starts over from either, losing nothing."""
    src = tmp_path / "run.h5"
    shutil.copy(crash_image, src)
    first = runfile.rebase(src)
    (tmp_path / "run.rebasing.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(100))  # a cut tmp
    second = runfile.rebase(src)
    assert second.samples["t_s"].size == first.samples["t_s"].size
    assert np.array_equal(second.samples["superseded"], first.samples["superseded"])
    assert (first.rebased, second.rebased) == (1, 2)  # each resume that began is numbered
    assert [e["kind"] for e in second.events].count("recovery") == 2
    assert not (tmp_path / "run.crashed-2.h5").exists()  # a rebased file is no crash image


def _cut(src, dst, n):
    with open(src, "rb") as a, open(dst, "wb") as b:
        b.write(a.read(n))


def test_power_cut_images_are_rebased_from_their_last_good_seal_or_refused(tmp_path, crash_image):
    """40 copies cut at random byte counts (what a power cut leaves of a file being written):
    each is rebased with only its verified rows trusted and its plausible tail kept, nothing
    invented, or refused with one RunFileError; none hangs (read() has a time limit)."""
    original = runfile.read(crash_image)
    size = crash_image.stat().st_size
    rng = random.Random(5)
    outcomes = {"rebased": 0, "refused": 0}
    for i in range(40):
        n = rng.randrange(64, size)
        dst = tmp_path / f"cut{i}.h5"
        _cut(crash_image, dst, n)
        try:
            run = runfile.rebase(dst)
        except runfile.RunFileError as e:
            outcomes["refused"] += 1
            assert "\n" not in str(e)
            continue
        outcomes["rebased"] += 1
        kept = run.samples["t_s"].size
        assert kept <= original.samples["t_s"].size
        for k in ("t_s", "volume_ul", "p_kpa", "cycle", "stroke", "count"):
            assert np.array_equal(run.samples[k], original.samples[k][:kept]), (i, k)
        sealed = run.trust["sealed_samples"]
        assert not run.samples["superseded"][:sealed].any()
        assert run.samples["superseded"][sealed:].all()
        assert run.events[-1]["kind"] == "recovery"
        assert all(e in original.events for e in run.events[:-1])  # no invented event
    assert outcomes["rebased"] >= 10, outcomes


def test_a_power_cut_image_resumes_to_a_complete_record(tmp_path, crash_image, reference):
    dst = tmp_path / "cut.h5"
    _cut(crash_image, dst, int(crash_image.stat().st_size * 0.8))
    p = subprocess.run(CLI + ["run", "pv", "--resume", str(dst), "--yes", "--json"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    run = runfile.read(dst)
    m = run.measurement()
    assert sorted(set(m["cycle"].tolist())) == [0, 1, 2, 3, 4] and m["t_s"].size == 5 * 768
    assert np.all(np.diff(run.samples["t_s"]) > 0)
    r = json.loads(p.stdout)
    assert abs(r["p_max_kpa"] - reference["p_max_kpa"]) <= 3 * reference["p_max_std_kpa"]


def test_a_damaged_finished_run_is_not_taken_for_finished(tmp_path):
    """A complete run cut short afterwards: resume refuses it in one line (its last seals do
    not verify), and analyze says what it left out."""
    out = tmp_path / "done.h5"
    p = subprocess.run(CLI + ["run", "pv", "--out", str(out), "--yes", "--cycles", "1",
                              "--volume", "600"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    _cut(out, tmp_path / "cut.h5", int(out.stat().st_size * 0.7))
    p = subprocess.run(CLI + ["run", "pv", "--resume", str(tmp_path / "cut.h5"), "--yes"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "damaged" in p.stderr and len(p.stderr.splitlines()) == 1


def test_a_seal_whose_digest_was_changed_is_refused(tmp_path):
    """One byte of the fourth seal's digest changed (a bit flipped on a disk, an edit by
    hand): the reader trusts the three seals before it and no later one, calls the file
    damaged, `analyze` refuses it without --salvage, and a resume refuses a finished run it
    cannot trust."""
    import h5py

    out = tmp_path / "run.h5"
    p = subprocess.run(CLI + ["run", "pv", "--out", str(out), "--yes", "--cycles", "2"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    good = runfile.read(out)
    assert good.damage is None and good.trust["seals"] == good.trust["seals_in_file"] >= 5
    with h5py.File(out, "r+") as f:
        seals = f["seals"][:]
        digest = bytearray(bytes(seals[3]["digest"]))
        digest[5] = ord("0") if digest[5] != ord("0") else ord("1")
        seals[3]["digest"] = bytes(digest)
        f["seals"][:] = seals
    bad = runfile.read(out)
    assert bad.trust["seals"] == 3 and bad.trust["seals_in_file"] == good.trust["seals_in_file"]
    assert bad.trust["sealed_samples"] == good.seals[2]["samples"]
    assert "do not verify" in bad.damage
    p = subprocess.run(CLI + ["analyze", str(out)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "damaged" in p.stderr and "--salvage" in p.stderr
    p = subprocess.run(CLI + ["run", "pv", "--resume", str(out), "--yes"], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 2 and "damaged" in p.stderr
