"""``--live``: the run's side of the live window.

The window runs in its own process (``python -m snapbench.live.app FEED``), fed through a
shared-memory ring (:mod:`feed`). A separate process, not a thread: its GUI thread holds no
lock the acquisition needs (CPython's GIL is per process), so a slow, frozen or crashed window
costs the run nothing, and the run's main thread keeps its Ctrl-C handling.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

from .feed import FeedWriter


def display_problem() -> str | None:
    """Why no window can open here, or None. A Qt platform chosen in QT_QPA_PLATFORM
    (offscreen, vnc, ...) is taken as the user's word."""
    if os.environ.get("QT_QPA_PLATFORM"):
        return None
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                 or os.environ.get("WAYLAND_DISPLAY")):
        return "no display (DISPLAY and WAYLAND_DISPLAY are unset)"
    import importlib.util

    if not any(importlib.util.find_spec(m) for m in ("PyQt6", "PySide6", "PyQt5", "PySide2")):
        return "no Qt binding installed (pip install PyQt6)"
    return None


class LiveLink:
    """A sink for the engine's events and an engine control, in front of the window's
    process. It says in one line (``say``) if the window fails to open; the run goes on."""

    CHECK_S = 0.5  # how often (wall time) the window's process is looked at
    OFFSCREEN_WAIT_S = 30.0

    def __init__(self, feed: FeedWriter, proc: subprocess.Popen, log_path: str, say) -> None:
        self.feed = feed
        self.proc = proc
        self.log_path = log_path
        self.say = say
        self._checked = time.monotonic()
        self._told = False

    def __call__(self, ev: dict) -> None:
        self.feed(ev)
        now = time.monotonic()
        if now - self._checked > self.CHECK_S:
            self._checked = now
            self._check()

    def poll(self) -> str | None:
        return self.feed.poll()

    def _check(self) -> None:
        if self._told:
            return
        state = self.feed.viewer
        if state == "failed":
            self._told = True
            self.say(f"live: the window could not open ({self.feed.message}); the run goes on "
                     "without it")
        elif state == "starting" and self.proc.poll() is not None:
            self._told = True
            self.say(f"live: the window's process ended before it opened (exit "
                     f"{self.proc.returncode}{self._last_log()}); the run goes on without it")

    def _last_log(self) -> str:
        try:
            with open(self.log_path, errors="replace") as fh:
                lines = [x.strip() for x in fh if x.strip()]
        except OSError:
            return ""
        return f": {lines[-1][:160]}" if lines else ""

    def finish(self) -> None:
        """The run has ended: tell the window, which keeps what it shows until it is closed
        (it outlives this process). An offscreen window, which nobody can close, ends by
        itself once everything is drawn: that is waited for (at most ``OFFSCREEN_WAIT_S``),
        so that what it saves is complete when the command returns."""
        self.feed.finish()
        self._check()
        if os.environ.get("QT_QPA_PLATFORM") in ("offscreen", "minimal"):
            try:
                self.proc.wait(self.OFFSCREEN_WAIT_S)
            except subprocess.TimeoutExpired:
                self.proc.terminate()
        self.feed.remove()
        try:
            os.unlink(self.log_path)
        except OSError:
            pass


def start(say, *, extra_env: dict | None = None) -> LiveLink | None:
    """Open the live window's process, or say in one line why not (None)."""
    problem = display_problem()
    if problem:
        say(f"live: {problem}; the run goes on without the window")
        return None
    feed = FeedWriter()
    fd, log = tempfile.mkstemp(prefix="snapbench-live-", suffix=".log")
    env = {**os.environ, **(extra_env or {})}
    try:
        proc = subprocess.Popen([sys.executable, "-m", "snapbench.live.app", feed.path],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=fd, env=env, start_new_session=True)
    except OSError as e:
        feed.remove()
        say(f"live: the window's process could not start ({e}); the run goes on without it")
        return None
    finally:
        os.close(fd)
    return LiveLink(feed, proc, log, say)
