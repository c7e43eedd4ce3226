"""The live window and the run viewer, headless (QT_QPA_PLATFORM=offscreen, pytest-qt).

The engine runs on the simulated rig in a thread here (virtual time), the window in the test's
main thread, joined by the same feed a `--live` run uses across processes."""

import json
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from snapbench.instruments.config import builtin_sim  # noqa: E402
from snapbench.live.decimate import Series, peak_decimate  # noqa: E402
from snapbench.live.feed import FeedReader, FeedWriter  # noqa: E402
from snapbench.live.sources import FileSource, LiveSource  # noqa: E402
from snapbench.records import runfile  # noqa: E402
from snapbench.protocols.engine import Answers  # noqa: E402
from snapbench.protocols.pv import PVParams  # noqa: E402
from snapbench.protocols.runner import run_pv  # noqa: E402

CLI = [sys.executable, "-m", "snapbench.cli"]
SMALL_PV = PVParams(cycles=2, volume_ul=600.0, settle_s=0.0, precondition_max=3)


@pytest.fixture
def feed(tmp_path):
    w = FeedWriter(str(tmp_path / "f.feed"))
    r = FeedReader(w.path)
    yield w, r
    r.close()
    w.close()


# --- the feed ----------------------------------------------------------------------------


def test_feed_carries_rows_events_and_commands(feed):
    w, r = feed
    w({"type": "run", "t_s": 0.0, "protocol": "pv", "params": {"cycles": np.int64(2)}})
    w({"type": "stroke_start", "t_s": 1.0, "cycle": 0, "stroke": 4, "volume_ul": 600.0,
       "phase": 0})
    for k in range(5):
        w({"type": "sample", "t_s": 1.0 + k, "volume_ul": 2.1 * k, "p_kpa": 0.5 * k,
           "cycle": 0, "phase": 0})
    w({"type": "stream", "t_s": np.array([9.0, 9.5]), "p_kpa": np.array([3.0, 4.0]),
       "cycle": 7})
    rows, events = r.read()
    assert [e["type"] for e in events] == ["run", "stroke_start"]
    assert events[0]["params"] == {"cycles": 2}
    assert rows.shape == (7, 6)
    assert rows[:5, 5].tolist() == [4] * 5  # the stroke the samples belong to
    np.testing.assert_allclose(rows[:5, 1], 2.1 * np.arange(5))
    assert np.isnan(rows[5:, 1]).all() and rows[5:, 4].tolist() == [2, 2]
    assert rows[5:, 3].tolist() == [7, 7]
    assert r.read()[0].size == 0  # only what is new
    assert w.poll() is None
    r.command("pause")
    assert w.poll() == "pause" and w.poll() is None
    r.command("pause")
    r.command("abort")
    r.command("resume")
    assert w.poll() == "abort"  # a later click never hides an abort
    r.set_viewer("closed")
    assert w.poll() == "detached"


def test_a_reader_that_falls_behind_loses_the_oldest_rows_and_says_so(tmp_path):
    w = FeedWriter(str(tmp_path / "s.feed"), sample_cap=64, event_cap=4096)
    r = FeedReader(w.path, sample_cap=64, event_cap=4096)
    for k in range(200):
        w({"type": "sample", "t_s": float(k), "volume_ul": 0.0, "p_kpa": 0.0, "cycle": 0,
           "phase": 0})
    for k in range(400):
        w({"type": "note", "t_s": float(k), "k": k})
    rows, events = r.read()
    assert rows[:, 0].tolist() == [float(k) for k in range(136, 200)]  # the newest 64
    assert r.lost_samples == 136
    assert events == [] and r.lost_events == 1  # lapped: dropped, and counted
    w({"type": "note", "t_s": 0.0, "k": -1})
    assert r.read()[1] == [{"type": "note", "t_s": 0.0, "k": -1}]  # and it goes on


# --- decimation --------------------------------------------------------------------------


@pytest.mark.parametrize("n", [500, 5_000, 300_000])
def test_series_view_keeps_every_column_extreme(n):
    """Whatever the size, the view's columns hold the true minimum and maximum of the
    samples they cover (a one-sample spike shows), and only the part in view is returned."""
    rng = np.random.default_rng(n)
    x = np.cumsum(rng.uniform(0.5, 1.5, n))
    y = np.cumsum(rng.normal(size=n))
    spike = n // 3
    y[spike] += 1e3
    s = Series()
    for a in range(0, n, 777):
        s.extend(x[a:a + 777], y[a:a + 777])
    xs, ys = s.view(x[0], x[-1], 800)
    assert ys.max() == y.max() and ys.min() == y.min()
    assert xs.size <= 2 * 800 + 8
    ref_x, ref_y = peak_decimate(x, y, 800)
    if n > 1600:
        assert ys.size >= 0.5 * ref_y.size
    lo, hi = x[n // 4], x[n // 2]
    xs, ys = s.view(lo, hi, 400)
    inside = (x >= lo) & (x <= hi)
    assert xs[0] <= lo and xs[-1] <= hi + (x[1:] - x[:-1]).max()
    assert ys.max() == pytest.approx(y[inside].max(), abs=1e-9) or ys.max() >= y[inside].max()
    # each column's extremes are the samples' own: min/max over the covered samples
    cover = (x >= xs[0]) & (x <= xs[-1])
    assert ys.max() <= y[cover | np.r_[cover[1:], False] | np.r_[False, cover[:-1]]].max()


# --- the window on a run in progress -----------------------------------------------------


def _run_in_thread(out, feed_w, params=SMALL_PV, **kw):
    box = {}

    def go():
        try:
            box["outcome"] = run_pv(out, builtin_sim(), params, answers=Answers(yes=True),
                                    progress=False, sinks=[feed_w], controls=[feed_w], **kw)
        except BaseException as e:  # noqa: BLE001 - the test reads it
            box["error"] = e
        finally:
            feed_w.finish()

    th = threading.Thread(target=go, daemon=True)
    th.start()
    return th, box


def _window(qtbot, source, **kw):
    from snapbench.live.window import LiveWindow

    win = LiveWindow(source, interval_ms=20, confirm_abort=False, **kw)
    qtbot.addWidget(win)
    win.resize(1000, 600)
    win.show()
    return win


def test_window_follows_a_pv_run_to_its_end_and_draws_the_curve(qtbot, tmp_path, feed):
    w, r = feed
    th, box = _run_in_thread(tmp_path / "run.h5", w)
    win = _window(qtbot, LiveSource(r))
    qtbot.waitUntil(lambda: not th.is_alive() and win.model.state == "finished",
                    timeout=120_000)
    qtbot.wait(100)  # a last frame
    assert box.get("outcome") is not None, box.get("error")
    run = runfile.read(tmp_path / "run.h5")
    m = run.samples
    steps = m["phase"] != 2
    # every row of the run is in the window's series, in order
    np.testing.assert_array_equal(win.model.p_t.x.view(), m["t_s"][steps])
    np.testing.assert_array_equal(win.model.p_t.y.view(), m["p_kpa"][steps])
    # the current curve is the last cycle's rows, drawn
    last = (m["phase"] == 0) & (m["cycle"] == m["cycle"][m["phase"] == 0].max())
    xd, yd = win.view.current.getData()
    np.testing.assert_array_equal(xd, m["volume_ul"][last])
    np.testing.assert_array_equal(yd, m["p_kpa"][last])
    # the markers: the run's own analysis, for the measured cycles
    a = box["outcome"].analysis
    ups = [mk for mk in win.model.markers if mk.symbol == "▲" and mk.phase == 0]
    downs = [mk for mk in win.model.markers if mk.symbol == "▼" and mk.phase == 0]
    assert len(ups) == len(downs) == 2
    assert np.mean([u.p_kpa for u in ups]) == pytest.approx(a["p_max_kpa"], abs=0.02)
    assert np.mean([d.p_kpa for d in downs]) == pytest.approx(a["p_min_kpa"], abs=0.02)
    shown = win.view.markers.data
    assert {s for s in shown["symbol"]} >= {"t1", "t", "t2", "t3"}
    assert "finished" in win.status.text() and "PV characterisation" in win.status.text()
    # the frame: the current curve's colour is on the PV plot, where the curve is
    img = win.view.pv.getViewBox().scene().views()[0].grab().toImage()
    ink = _pixels(img, (0x11, 0x11, 0x11))
    assert ink > 300, ink


def _pixels(img, rgb, tol=10) -> int:
    from pyqtgraph.Qt import QtGui

    img = img.convertToFormat(QtGui.QImage.Format.Format_RGB32)
    ptr = img.constBits()
    ptr.setsize(img.sizeInBytes())
    a = np.frombuffer(ptr, np.uint8).reshape(img.height(), img.bytesPerLine())[:, :img.width() * 4]
    a = a.reshape(img.height(), img.width(), 4)
    b, g, r = a[..., 0].astype(int), a[..., 1].astype(int), a[..., 2].astype(int)
    return int(((abs(r - rgb[0]) <= tol) & (abs(g - rgb[1]) <= tol)
                & (abs(b - rgb[2]) <= tol)).sum())


def test_buttons_pause_resume_and_abort_the_engine(qtbot, tmp_path, feed):
    w, r = feed
    out = tmp_path / "run.h5"
    th, box = _run_in_thread(out, w, params=PVParams(cycles=5, volume_ul=600.0, settle_s=0.0))
    win = _window(qtbot, LiveSource(r))
    qtbot.waitUntil(lambda: win.model.state == "running", timeout=60_000)
    qtbot.mouseClick(win.buttons["pause"], qtbot_button())
    qtbot.waitUntil(lambda: win.model.state == "paused", timeout=60_000)
    assert win.buttons["resume"].isEnabled() and not win.buttons["pause"].isEnabled()
    n = len(win.model.p_t)
    qtbot.wait(600)  # paused: the rig does nothing (its clock is virtual: it would race on)
    assert len(win.model.p_t) == n and th.is_alive()
    qtbot.mouseClick(win.buttons["resume"], qtbot_button())
    qtbot.waitUntil(lambda: win.model.state == "running" and len(win.model.p_t) > n + 50,
                    timeout=60_000)
    qtbot.mouseClick(win.buttons["abort"], qtbot_button())
    qtbot.waitUntil(lambda: not th.is_alive(), timeout=60_000)
    assert isinstance(box.get("error"), KeyboardInterrupt)  # the operator's abort path
    qtbot.waitUntil(lambda: win.model.state == "aborted", timeout=10_000)
    run = runfile.read(out)
    kinds = [e["kind"] for e in run.events]
    assert run.status == "aborted"
    assert kinds.index("pause") < kinds.index("resume") < kinds.index("abort")
    assert run.events[kinds.index("safe")]["data"]["pump"] == "stopped"
    # the measurement did not finish: aborted within the run, not at its end
    assert (run.samples["phase"] == 0).sum() < 5 * 2 * round(600 / 2.1)


def qtbot_button():
    from pyqtgraph.Qt import QtCore

    return QtCore.Qt.MouseButton.LeftButton


def test_nothing_is_redrawn_when_nothing_changed(qtbot, tmp_path, feed):
    w, r = feed
    th, box = _run_in_thread(tmp_path / "run.h5", w,
                             params=PVParams(cycles=1, volume_ul=400.0, settle_s=0.0,
                                             precondition_max=2))
    win = _window(qtbot, LiveSource(r))
    qtbot.waitUntil(lambda: not th.is_alive() and win.model.state == "finished",
                    timeout=120_000)
    qtbot.wait(100)
    win.timer.stop()
    before = win.redraws
    for _ in range(5):
        win.tick()
    assert win.redraws == before
    # a zoom is a change: the long series are cut to the new view
    vb = win.view.pt.getViewBox()
    x0, x1 = win.model.p_t.extent()
    vb.setXRange(x0, x0 + 0.1 * (x1 - x0), padding=0)
    win.tick()
    assert win.redraws > before
    shown_x, _ = win.view.traces[0].item.getData()
    assert shown_x.min() >= x0 - 1 and shown_x.max() <= x0 + 0.1 * (x1 - x0) + 1


# --- the other protocols, through the viewer ---------------------------------------------


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """`snapbench gallery`: small PV, piano (both with --live: the window in its own
    process, saving its last frame), sweep, load and fatigue runs on the simulated rig, a
    figure of each and the Preisach plane."""
    from snapbench.cli.gallery import RUNS

    d = tmp_path_factory.mktemp("gallery")
    p = subprocess.run(CLI + ["gallery", "--out", str(d)], capture_output=True,
                       text=True, timeout=900)
    assert p.returncode == 0, p.stderr
    for name, _, _ in RUNS:
        if name:
            assert (d / name).stat().st_size > 10_000, name
    out = {kind: d / "runs" / f"{kind}.h5" for kind in ("pv", "sweep", "load", "fatigue",
                                                        "piano")}
    out["piano-live.png"] = d / "live-piano.png"
    out["pv-live.png"] = d / "live-pv.png"
    return out


@pytest.mark.parametrize("kind", ["sweep", "load", "fatigue", "piano"])
def test_viewer_builds_each_protocols_view_on_its_run(qtbot, runs, kind):
    from snapbench.live import window as W

    src = FileSource(runs[kind])
    win = _window(qtbot, src)
    qtbot.waitUntil(lambda: src.finished and win.view is not None, timeout=30_000)
    qtbot.wait(200)
    run = runfile.read(runs[kind])
    assert type(win.view) is W.VIEWS[kind]
    assert len(win.model.p_t) == int((run.samples["superseded"] == 0).sum())
    if kind in ("sweep", "load"):
        labels = [s.label for s in win.model.segments]
        par = run.parameters
        assert labels == ([f"{r:g} µL/s" for r in par["rates_ul_s"]] if kind == "sweep" else
                          [f"F = {f:.2f} N ({m:g} g)"
                           for m, f in zip(par["masses_g"], par["forces_n"])])
        assert len(labels) > 2
        # the earlier segment's curves in its own item, with its legend entry
        assert ("seg", 0) in win.view.groups
    if kind == "fatigue":
        assert len(win.model.fatigue["peak_kpa"]) == run.cycles.size == 10_000
        x, y = win.view.traces[1].item.getData()  # plateaus held: about 30 kPa
        assert np.median(y) == pytest.approx(30.0, abs=0.5)
        counts = sorted({e["data"]["loading_cycles"] for e in run.events
                         if e["kind"] == "segment"})
        assert [t[0] for t in win.model.trend] == counts and counts[-1] == 10_000
    if kind == "piano":
        params = run.parameters
        assert set(win.model.keys) == set(params["thresholds"])
        presses = sum(len(v) for v in win.model.keys.values())
        assert presses == sum(1 for e in run.events if e["kind"] == "key"
                              and e["data"]["edge"] == "press")
        assert len(win.view.bars) == len(win.model.keys)


def test_live_windows_in_their_own_process_drew_the_run(runs):
    from pyqtgraph.Qt import QtGui

    img = QtGui.QImage(str(runs["piano-live.png"]))
    assert img.width() >= 800
    assert _pixels(img, (0x1f, 0x77, 0xb4), tol=12) > 2000  # the supply pressure trace
    img = QtGui.QImage(str(runs["pv-live.png"]))
    assert _pixels(img, (0x11, 0x11, 0x11)) > 300  # the current PV curve


def test_viewer_follows_a_run_another_process_is_writing(qtbot, tmp_path):
    """A writer process appends rows in blocks (the real RunWriter, SWMR); the viewer sees
    them arrive while the file says running, and ends with every row, once, in order."""
    path = tmp_path / "growing.h5"
    go = tmp_path / "go"
    script = f"""
import time, numpy as np, os
from snapbench.records.runfile import RunWriter
w = RunWriter({str(path)!r}, protocol="pv", parameters={{}}, rig={{}}, calibration={{}},
              actuator={{}}, notes="")
open({str(go)!r}, "w").close()
for b in range(30):
    t = b * 10 + np.arange(10.0)
    w.append({{"t_s": t, "volume_ul": t * 2.1, "p_kpa": np.sin(t), "p_std_kpa": 0 * t,
              "count": np.full(10, 20), "cycle": np.zeros(10), "stroke": np.zeros(10),
              "direction": np.ones(10), "phase": np.zeros(10)}})
    w.flush()
    time.sleep(0.1)
w.close("complete")
"""
    proc = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.monotonic() + 60
        while not go.exists():
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.05)
        time.sleep(0.3)
        src = FileSource(path)
        win = _window(qtbot, src)
        seen_running = []

        def progress():
            seen_running.append((len(win.model.p_t), src.finished))
            return src.finished

        qtbot.waitUntil(progress, timeout=60_000)
        qtbot.wait(100)
    finally:
        proc.wait(timeout=60)
    counts = [n for n, fin in seen_running if not fin]
    assert any(0 < n < 300 for n in counts), counts  # followed while growing
    assert len(set(counts)) > 3  # in several steps
    np.testing.assert_array_equal(win.model.p_t.x.view(), np.arange(300.0))


def test_viewer_refuses_what_is_not_a_run_file_in_one_line(tmp_path):
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"\x89HDF\r\n\x1a\n" + os.urandom(4000))
    for path in (junk, tmp_path / "missing.h5"):
        p = subprocess.run(CLI + ["view", str(path), "--snapshot", str(tmp_path / "v.png")],
                           capture_output=True, text=True, timeout=120)
        assert p.returncode == 2, p.stderr
        assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


def test_live_without_a_display_says_so_and_runs_on(tmp_path):
    env = {k: v for k, v in os.environ.items()
           if k not in ("DISPLAY", "WAYLAND_DISPLAY", "QT_QPA_PLATFORM")}
    out = tmp_path / "r.h5"
    p = subprocess.run(CLI + ["run", "pv", "--rig", "sim", "--yes", "--cycles", "1",
                              "--volume", "600", "--out", str(out), "--live", "--json"],
                       capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0, p.stderr
    lines = [x for x in p.stderr.splitlines() if x.strip() and not x.startswith("SIM  ")]
    assert lines == ["live: no display (DISPLAY and WAYLAND_DISPLAY are unset); the run goes "
                     "on without the window"], p.stderr
    assert json.loads(p.stdout)["p_max_kpa"] > 0
