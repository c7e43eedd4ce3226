"""The protocol engine: plans are generators of messages, run by one engine.

A plan yields messages (:class:`Stroke`, :class:`Prompt`, :class:`Checkpoint`, ...) and receives
each one's result. The engine owns what every protocol needs and none should re-implement:

* **safety**: a pressure ceiling and floor checked on every step (the rig is vented and the pump
  stopped on a violation), syringe travel (the pump driver's limits), and the safe state on any
  error, abort or crash;
* **pause and abort**: the first Ctrl-C pauses at the next checkpoint, a second aborts safely;
* **checkpoints**: the plan's state is stored in the run file so a crashed run resumes;
* **operator prompts**: answered interactively, by ``--yes``, or from an answer file; on the
  simulated rig a prompt's physical action (turning the stopcock) is performed by the simulated
  operator;
* **one event stream** to sinks: the run-file writer, console progress, the live window;
* **controls**: anything that can ask for a pause, a resume or an abort besides Ctrl-C (the
  live window's buttons) is polled at every step and message.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
from dataclasses import dataclass, field
from typing import Any, Callable, Generator, Iterable, Protocol

import numpy as np

from ..errors import InputError, read_text, untrusted
from ..instruments.base import InstrumentError
from ..instruments.transducer import LOG_RATE_HZ

from ..records.runfile import RunWriter


# --- messages --------------------------------------------------------------------------------


@dataclass
class Stroke:
    """Move ``volume_ul`` (+ in, - out) at ``rate_ul_s``, measuring every step; returns the
    list of StepSample."""

    volume_ul: float
    rate_ul_s: float
    cycle: int = 0
    stroke: int = 0
    phase: int = 0  # 0 measurement, 1 preconditioning


@dataclass
class Draw:
    """Fill the syringe from the reservoir (no samples recorded)."""

    volume_ul: float
    rate_ul_s: float


@dataclass
class Wait:
    seconds: float


@dataclass
class Zero:
    """Zero-offset calibration of the transducer; returns the offset (V). With
    ``offset_v``, that offset (an earlier attempt's) is restored without measuring: a run
    resumed under pressure, where no zero can be taken."""

    seconds: float = 1.0
    offset_v: float | None = None


@dataclass
class MarkVolumeZero:
    """The actuator volume is zero from here on."""


@dataclass
class Prompt:
    """Ask the operator. ``action`` is what the simulated operator does, e.g. ("stopcock",
    "reservoir"). Returns the answer (True for a confirmation)."""

    key: str
    text: str
    action: tuple | None = None
    motor: str | None = None  # the branch a motorised stopcock takes instead of the operator


@dataclass
class Checkpoint:
    """Seal the run file here: a resume continues from ``state`` (the plan's position)."""

    state: dict


@dataclass
class VerifyVented:
    """The valve must read vented; a stuck valve stops the run (InstrumentError)."""


@dataclass
class Play:
    """A pressure signal on the valve's shared line (S7.4): each of ``levels_kpa`` held for
    ``step_s``, the supply pressure streamed at ``log_rate_hz`` (mains-period means to the
    samples as phase 2, ``cycle`` = the step) and the key contacts polled every ``poll_s``
    (each press and release an event). Ends vented."""

    levels_kpa: tuple
    step_s: float
    log_rate_hz: float = LOG_RATE_HZ
    poll_s: float = 0.005


@dataclass
class Now:
    """Returns the rig clock's time (s): a plan that waits until a moment asks for it."""


@dataclass
class Log:
    """Log the pressure for ``seconds`` with the pump and valve as they are (a hold at
    constant volume, a step response): mains-period means at ``log_rate_hz`` to the samples
    as phase 2 (``cycle`` = ``cycle``), checked against the ceiling and for an abort every
    ``block_s``. Returns the number of rows logged."""

    seconds: float
    cycle: int = 0
    log_rate_hz: float = LOG_RATE_HZ
    block_s: float = 0.5


@dataclass
class Load:
    """Cyclic loading through the valve (S3.4): loading cycles ``first .. first + cycles - 1``
    of a campaign, each a ``shape`` (analysis.fatigue.Trapezoid) played by the DAQ output at
    ``ao_rate_hz``, the transducer logged at ``log_rate_hz`` and read every ``block_cycles``.

    Every cycle's summary goes to the run file's cycles table, and the mains-period means of
    every ``trace_every``-th cycle (and of a cycle that fails) to the samples as phase 2. The
    loading stops (InstrumentError) at the first cycle whose step between the plateaus misses
    the signal's by more than ``tol_kpa`` (a burst, a leak, a valve that does not vent) or
    that peaks above the pressure ceiling. Returns the number of cycles done."""

    shape: Any
    first: int
    cycles: int
    ao_rate_hz: float = 100.0
    log_rate_hz: float = LOG_RATE_HZ
    block_cycles: int = 10
    trace_every: int = 1000
    tol_kpa: float = 1.0
    planned: int = 0  # the campaign's total, for progress


@dataclass
class Note:
    """An event for the stream and the run file (e.g. the sync signal of a stroke)."""

    kind: str
    data: dict = field(default_factory=dict)


Plan = Generator[Any, Any, None]
# events for the sinks, not the run file (which has the rows they carry, or the attempt)
STREAM_ONLY = ("sample", "stream", "cycles", "loading_progress", "run")
COMMANDS = ("pause", "resume", "abort")


class Control(Protocol):
    """Asks the engine to pause (at the next checkpoint), resume or abort; polled, so the one
    asking never waits on the run."""

    def poll(self) -> str | None:
        """The latest command ("pause", "resume", "abort"), None, or "detached" once it can
        ask no more (a closed window)."""


class Aborted(Exception):
    pass


@dataclass
class Limits:
    p_ceiling_kpa: float = 60.0
    p_floor_kpa: float = -30.0


class Answers:
    """Prompt answers: interactive, all-yes, or scripted from a JSON/TOML file of key -> answer."""

    def __init__(self, *, yes: bool = False, script: dict | None = None,
                 ask: Callable[[str], str] | None = None) -> None:
        self.yes = yes
        self.script = dict(script or {})
        self.ask = ask

    @classmethod
    def from_file(cls, path: str, known: Iterable[str]) -> "Answers":
        """Answers from a JSON object or a TOML table of prompt key = true (confirm) or false
        (decline: the run stops safely at that prompt). Keys must be among ``known``."""
        return cls(script=_read_answers(path, tuple(known)))

    def missing(self, keys: Iterable[str]) -> list[str]:
        """The prompts among ``keys`` that would need somebody at the keyboard."""
        if self.yes or (self.ask is not None and sys.stdin is not None and sys.stdin.isatty()):
            return []
        return [k for k in keys if k not in self.script]

    def answer(self, p: Prompt):
        if p.key in self.script:
            if self.script[p.key] is False:
                raise Aborted(f"the answer file declines {p.key!r}")
            return self.script[p.key]
        if self.yes:
            return True
        if self.ask is None or not sys.stdin or not sys.stdin.isatty():
            raise Aborted(f"prompt {p.key!r} needs an answer: run interactively, pass --yes, or "
                          "give an answer file")
        reply = self.ask(f"{p.text} [Enter to continue, 'abort' to stop] ")
        if reply.strip().lower() in ("abort", "a", "q", "quit", "no", "n"):
            raise Aborted(f"operator declined {p.key!r}")
        return True


@untrusted("answer file")
def _read_answers(path: str, known: tuple[str, ...]) -> dict:
    import tomllib

    text = read_text(path, "answer file (JSON or TOML)", limit=1 << 20)
    try:
        data = json.loads(text)
    except json.JSONDecodeError:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise InputError(f"answer file {path}: neither JSON nor TOML ({e})") from None
    if not isinstance(data, dict):
        raise InputError(f"answer file {path}: expected a table of prompt key = true")
    unknown = [k for k in data if k not in known]
    if unknown:
        raise InputError(f"answer file {path}: unknown prompt {unknown[0]!r}; this protocol's "
                         f"prompts are {', '.join(known)}")
    bad = [k for k, v in data.items() if not isinstance(v, bool)]
    if bad:
        raise InputError(f"answer file {path}: {bad[0]} = {data[bad[0]]!r}: answer true "
                         "(confirm) or false (decline and stop)")
    return data


class Engine:
    """Runs a plan on a rig, streaming events to sinks and samples to the run writer."""

    def __init__(self, rig, writer: RunWriter | None, *, answers: Answers, limits: Limits,
                 sinks: Iterable[Callable[[dict], None]] = (),
                 controls: Iterable[Control] = (),
                 complete_status: str = "complete") -> None:
        self.complete_status = complete_status
        self.rig = rig
        self.writer = writer
        self.answers = answers
        self.limits = limits
        self.sinks = list(sinks)
        self.controls = list(controls)
        self._resume_requested = False
        self.pause_requested = False
        self.abort_requested = False
        self._interrupts = 0

    # --- events ------------------------------------------------------------------------------

    def emit(self, event: dict) -> None:
        for sink in self.sinks:
            sink(event)
        if self.writer is not None and event["type"] not in STREAM_ONLY:
            data = {k: v for k, v in event.items() if k not in ("type", "t_s")}
            self.writer.event(event.get("t_s", self.rig.clock.now()), event["type"], **data)

    # --- Ctrl-C ------------------------------------------------------------------------------

    def _on_sigint(self, signum, frame):
        self._interrupts += 1
        if self._interrupts == 1:
            self.pause_requested = True
            # a raw write: printing to sys.stderr from a signal handler can land inside the
            # progress bar's own write to it and raise "reentrant call" in the main flow
            with contextlib.suppress(OSError):
                os.write(2, b"\npausing at the next checkpoint (Ctrl-C again to abort safely)\n")
        else:
            # not raised here: a handler can run inside a weakref callback or a finaliser,
            # where Python prints and drops the exception; the run loop raises it instead
            self.abort_requested = True

    def _check_abort(self) -> None:
        if self.controls:
            self._poll_controls()
        if self.abort_requested:
            raise KeyboardInterrupt

    def _poll_controls(self) -> bool:
        """Take in the controls' commands; False when every control has detached."""
        attached = False
        for c in self.controls:
            cmd = c.poll()
            attached |= cmd != "detached"
            if cmd == "pause":
                self.pause_requested = True
            elif cmd == "resume":
                self._resume_requested = True
            elif cmd == "abort":
                self.abort_requested = True
        return attached

    # --- the loop ----------------------------------------------------------------------------

    def run(self, plan: Plan) -> str:
        """Run to the end; returns the final status (``complete_status`` or "aborted")."""
        old = None
        try:
            old = signal.signal(signal.SIGINT, self._on_sigint)
        except ValueError:  # not the main thread
            old = None
        status = "aborted"
        try:
            with self.rig.guarded():
                result = None
                while True:
                    self._check_abort()
                    try:
                        msg = plan.send(result)
                    except StopIteration:
                        break
                    result = self._do(msg)
            status = self.complete_status
        except KeyboardInterrupt:
            self.emit({"type": "abort", "t_s": self.rig.clock.now(), "reason": "operator Ctrl-C"})
            raise
        except Aborted as e:
            self.emit({"type": "abort", "t_s": self.rig.clock.now(), "reason": str(e)})
            raise
        except InstrumentError as e:
            self.emit({"type": "fault", "t_s": self.rig.clock.now(), "instrument": e.instrument,
                       "what": e.what, "check": e.check})
            raise
        finally:
            safe = self.rig.safe()
            self.safe_state = safe
            exc = sys.exc_info()[1]
            if exc is not None:
                with contextlib.suppress(AttributeError):
                    exc.safe_state = safe  # for whoever reports the stop
            if old is not None:
                signal.signal(signal.SIGINT, old)
            with contextlib.suppress(Exception):  # never mask why the run ended
                self.emit({"type": "safe", "t_s": self.rig.clock.now(), **safe})
            if self.writer is not None:
                self.writer.close(status)
        return status

    def _do(self, msg):
        rig = self.rig
        now = rig.clock.now
        if isinstance(msg, Stroke):
            self.emit({"type": "stroke_start", "t_s": now(), "cycle": msg.cycle,
                       "stroke": msg.stroke, "volume_ul": msg.volume_ul, "phase": msg.phase,
                       "rate_ul_s": msg.rate_ul_s})
            direction = 1 if msg.volume_ul > 0 else -1

            def sink(s):
                self._check_abort()  # every step: a second Ctrl-C stops within one
                if s.p_kpa < self.limits.p_floor_kpa:
                    raise InstrumentError("rig", f"pressure {s.p_kpa:.1f} kPa below the floor "
                                          f"{self.limits.p_floor_kpa:g} kPa",
                                          "the tubing for a collapse or a closed stopcock")
                if self.writer is not None:
                    self.writer.append({
                        "t_s": [s.t_s], "volume_ul": [s.volume_ul], "p_kpa": [s.p_kpa],
                        "p_std_kpa": [s.p_std_kpa], "count": [s.count], "cycle": [msg.cycle],
                        "stroke": [msg.stroke], "direction": [direction], "phase": [msg.phase]})
                ev = {"type": "sample", "t_s": s.t_s, "volume_ul": s.volume_ul,
                      "p_kpa": s.p_kpa, "cycle": msg.cycle, "phase": msg.phase}
                for f in self.sinks:
                    f(ev)

            samples = rig.stroke(msg.volume_ul, msg.rate_ul_s, sink,
                                 p_ceiling_kpa=self.limits.p_ceiling_kpa)
            self.emit({"type": "stroke_end", "t_s": now(), "cycle": msg.cycle,
                       "stroke": msg.stroke, "steps": len(samples)})
            return samples
        if isinstance(msg, Load):
            return self._load(msg)
        if isinstance(msg, Now):
            return rig.clock.now()
        if isinstance(msg, Play):
            return self._play(msg)
        if isinstance(msg, Log):
            return self._log(msg)
        if isinstance(msg, Draw):
            rig.pump.draw(msg.volume_ul, msg.rate_ul_s)
            self.emit({"type": "draw", "t_s": now(), "volume_ul": msg.volume_ul})
            return None
        if isinstance(msg, Wait):
            rig.clock.sleep(msg.seconds)
            return None
        if isinstance(msg, Zero):
            if msg.offset_v is not None:
                rig.transducer.offset_v = float(msg.offset_v)
                self.emit({"type": "zero", "t_s": now(), "offset_v": msg.offset_v,
                           "restored": True})
                return float(msg.offset_v)
            offset = rig.transducer.zero(msg.seconds)
            self.emit({"type": "zero", "t_s": now(), "offset_v": offset})
            return offset
        if isinstance(msg, VerifyVented):
            kpa = rig.verify_vented()
            if kpa is not None and abs(kpa) > 0.5:
                self.emit({"type": "valve", "t_s": now(), "vented_kpa": kpa})
            return kpa
        if isinstance(msg, MarkVolumeZero):
            rig.mark_volume_zero()
            return None
        if isinstance(msg, Prompt) and msg.motor and rig.stopcock is not None:
            rig.stopcock.turn(msg.motor)
            self.emit({"type": "stopcock", "t_s": now(), "branch": msg.motor, "key": msg.key})
            return True
        if isinstance(msg, Prompt):
            self.emit({"type": "prompt", "t_s": now(), "key": msg.key, "text": msg.text})
            answer = self.answers.answer(msg)
            if msg.action is not None and rig.sim is not None:
                _simulated_operator(rig.sim, msg.action)
            self.emit({"type": "answer", "t_s": now(), "key": msg.key, "answer": answer})
            return answer
        if isinstance(msg, Checkpoint):
            t = now()
            self.emit({"type": "checkpoint", "t_s": t, **msg.state})
            if self.writer is not None:
                self.writer.seal(t, msg.state)  # covers every row so far, this event included
            if self.pause_requested:
                self._pause()
            return None
        if isinstance(msg, Note):
            self.emit({"type": msg.kind, "t_s": now(), **msg.data})
            return None
        raise TypeError(f"unknown plan message {msg!r}")

    def _load(self, msg: Load) -> int:
        from ..analysis.fatigue import cycle_summaries

        rig = self.rig
        shape = msg.shape
        self.emit({"type": "loading", "t_s": rig.clock.now(), "first_cycle": msg.first,
                   "cycles": msg.cycles})
        done = [0]

        def on_block(j, k, t0, t, p, p_std, count):
            self._check_abort()
            rows = cycle_summaries(t, p, t0, j, k, shape, msg.tol_kpa)
            rows["cycle"] += msg.first
            over = rows["peak_kpa"] > self.limits.p_ceiling_kpa
            bad = np.flatnonzero((rows["reached"] == 0) | over)
            if bad.size:
                rows = rows[:bad[0] + 1]
            self._trace(rows, t, p, p_std, count, msg, failed=bool(bad.size))
            if self.writer is not None:
                self.writer.append_cycles(rows)
            done[0] = j + rows.size
            last = rows[-1]
            for f in self.sinks:
                f({"type": "cycles", "t_s": float(last["t_s"]), "rows": rows})
                f({"type": "loading_progress", "t_s": float(last["t_s"]),
                   "cycle": int(last["cycle"]) + 1, "planned": msg.planned,
                   "peak_kpa": float(last["peak_kpa"]), "high_kpa": float(last["high_kpa"]),
                   "low_kpa": float(last["low_kpa"])})
            if bad.size:
                c = int(last["cycle"])
                if over[bad[0]]:
                    raise InstrumentError(
                        "rig", f"overpressure in loading cycle {c + 1}: {last['peak_kpa']:.1f} "
                        f"kPa > ceiling {self.limits.p_ceiling_kpa:g} kPa",
                        "the valve's setpoint and its supply regulator")
                raise InstrumentError(
                    "actuator", f"loading cycle {c + 1} missed its plateaus: held "
                    f"{last['high_kpa']:.1f} and {last['low_kpa']:.1f} kPa, a step of "
                    f"{last['high_kpa'] - last['low_kpa']:.1f} for "
                    f"{shape.high_kpa - shape.low_kpa:g} (a burst or a leak?)",
                    "the actuator membrane, the water reservoir's level and the loading line")

        rig.cyclic_load(shape.samples(msg.ao_rate_hz), msg.ao_rate_hz, msg.cycles, on_block,
                        log_rate_hz=msg.log_rate_hz, block_periods=msg.block_cycles)
        self.emit({"type": "loaded", "t_s": rig.clock.now(), "cycles": done[0]})
        return done[0]

    def _play(self, msg: Play) -> int:
        rig = self.rig
        clock = rig.clock
        presses = 0
        with rig.guarded():
            rig.keys.poll()  # what was pressed before the signal is not part of it
            rig.transducer.set_rate(msg.log_rate_hz)
            try:
                count = rig.transducer.per_period
                for k, level in enumerate(msg.levels_kpa):
                    self._check_abort()
                    rig.valve.set_kpa(float(level))
                    t0 = clock.now()
                    self.emit({"type": "step", "t_s": t0, "step": k, "kpa": float(level)})
                    end = t0 + msg.step_s
                    while clock.now() < end - 1e-9:
                        before = clock.now()
                        t, p, s = rig.transducer.read_means(min(end, before + msg.poll_s))
                        if clock.now() <= before:  # less than a sample was left to read
                            clock.sleep(min(msg.poll_s, end - before))
                        for e in rig.keys.poll():
                            presses += e.kind == "press"
                            self.emit({"type": "key", "t_s": e.t, "note": e.note,
                                       "edge": e.kind, "step": k})
                        self._stream(t, p, s, count, k)
            finally:
                rig.valve.vent()
                rig.transducer.set_rate(rig.config.transducer.sample_rate_hz)
        return presses

    def _log(self, msg: Log) -> int:
        rig, clock = self.rig, self.rig.clock
        rows = 0
        rig.transducer.set_rate(msg.log_rate_hz)
        try:
            count = rig.transducer.per_period
            end = clock.now() + msg.seconds
            while clock.now() < end - 1e-9:
                self._check_abort()
                before = clock.now()
                t, p, s = rig.transducer.read_means(min(end, before + msg.block_s))
                if clock.now() <= before:  # less than a period was left to read
                    clock.sleep(min(msg.block_s, end - before))
                if p.size and float(p.max()) > self.limits.p_ceiling_kpa:
                    raise InstrumentError("rig", f"overpressure while logging: {p.max():.1f} "
                                          f"kPa > ceiling {self.limits.p_ceiling_kpa:g} kPa",
                                          "the actuator's volume and the pump")
                self._stream(t, p, s, count, msg.cycle)
                rows += t.size
        finally:
            rig.transducer.set_rate(rig.config.transducer.sample_rate_hz)
        return rows

    def _trace(self, rows, t, p, p_std, count: int, msg: Load, *, failed: bool) -> None:
        """The decimated raw record: the means of the cycles that are kept in full."""
        keep = rows["cycle"] % msg.trace_every == 0
        if failed:
            keep[-1] = True
        if not keep.any():
            return
        T = msg.shape.period_s
        for r in rows[keep]:
            m = (t >= r["t_s"]) & (t < r["t_s"] + T)
            self._stream(t[m], p[m], p_std[m], count, r["cycle"])

    def _stream(self, t, p, p_std, count: int, cycle: int) -> None:
        """Pressure-stream rows (phase 2: no syringe volume, no direction) for ``cycle``: to
        the run file, and to the sinks as one "stream" event (arrays)."""
        n = t.size
        if n == 0:
            return
        if self.sinks:
            ev = {"type": "stream", "t_s": t, "p_kpa": p, "cycle": int(cycle)}
            for f in self.sinks:
                f(ev)
        if self.writer is None:
            return
        self.writer.append({
            "t_s": t, "volume_ul": np.full(n, np.nan), "p_kpa": p, "p_std_kpa": p_std,
            "count": np.full(n, count), "cycle": np.full(n, cycle), "stroke": np.full(n, -1),
            "direction": np.zeros(n), "phase": np.full(n, 2)})

    def _pause(self) -> None:
        self.rig.safe()
        self.emit({"type": "pause", "t_s": self.rig.clock.now()})
        self._resume_requested = False
        if self.controls and self._wait_for_controls():
            self.pause_requested = False
            self._interrupts = 0
            self.emit({"type": "resume", "t_s": self.rig.clock.now()})
            return
        if self.answers.yes or not sys.stdin or not sys.stdin.isatty():
            raise Aborted("paused without an operator to resume: stopped at the checkpoint")
        # at the prompt Ctrl-C must interrupt input() itself: Python's own handler does that
        handler = signal.signal(signal.SIGINT, signal.default_int_handler)
        try:
            input("paused at a checkpoint: Enter resumes, Ctrl-C aborts ")
        finally:
            signal.signal(signal.SIGINT, handler)
        self.pause_requested = False
        self._interrupts = 0
        self.emit({"type": "resume", "t_s": self.rig.clock.now()})


    def _wait_for_controls(self) -> bool:
        """Paused: wait for a control's resume (True) or abort (KeyboardInterrupt, as a second
        Ctrl-C); False once every control has detached (the terminal takes over).

        The wait is the operator's, in wall time, whatever the rig's clock: the rig is safe
        and a simulated rig must not age while nobody looks."""
        import time

        while self._poll_controls():
            if self.abort_requested:
                raise KeyboardInterrupt
            if self._resume_requested:
                self._resume_requested = False
                return True
            time.sleep(0.05)
        return False


def _simulated_operator(sim, action: tuple) -> None:
    kind, value = action
    if kind == "stopcock":
        sim.set_stopcock(value)
    elif kind == "load":
        sim.set_load(value)


def curve_change(a: list, b: list) -> float:
    """RMS pressure difference (kPa) between two strokes over their common steps."""
    n = min(len(a), len(b))
    if n == 0:
        return float("inf")
    pa = np.array([s.p_kpa for s in a[:n]])
    pb = np.array([s.p_kpa for s in b[:n]])
    return float(np.sqrt(np.mean((pa - pb) ** 2)))
