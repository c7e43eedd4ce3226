"""snapbench as a Python library: the bench, its runs and the design tools from a script or
a notebook (docs/python.md). Everything here is what the CLI does, through the same code:
the same checks, the same engine, the same run files, the same named errors
(:class:`InputError` for bad input, :class:`InstrumentError` for a fault of the rig).

    import snapbench as sb

    with sb.Bench("sim", sim_actuator="pmax=13.3kPa pmin=4.3kPa") as bench:
        result = bench.run("pv", "d5.h5", cycles=3)
    run = sb.read_run("d5.h5")
    sb.plot(run, ax)
"""

from __future__ import annotations

import dataclasses
import threading
from pathlib import Path
from typing import Any, Iterable, Sequence

from .errors import InputError
from .instruments.base import InstrumentError
from .records.runfile import Run, RunFileError

__all__ = ["Bench", "RunHandle", "RunResult", "read_run", "analyze", "plot", "list_protocols",
           "chart", "query", "design_sequence", "design_actuators", "play", "InputError",
           "InstrumentError", "RunFileError"]


@dataclasses.dataclass(frozen=True)
class RunResult:
    """How a run ended: its file, its status ("complete", "resumed", "aborted", ...), its
    analysis (None unless it finished) and whether a resume found it already finished."""

    path: Path
    status: str
    analysis: dict | None
    already_finished: bool = False


class _Commands:
    """The engine's control (:class:`..protocols.engine.Control`) that a handle's methods
    feed: polled by the engine at every step, so no call here waits on the run."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pending: list[str] = []

    def put(self, cmd: str) -> None:
        with self._lock:
            self._pending.append(cmd)

    def poll(self) -> str | None:
        with self._lock:
            return self._pending.pop(0) if self._pending else None


class RunHandle:
    """A run going on in a background thread (:meth:`Bench.start`). ``pause()`` stops it
    safely at its next checkpoint (pump stopped, valve vented) until ``resume()``, and
    returns once it has; ``state`` says "running", "paused" or "ended";
    ``stop()`` aborts it safely at once, its file resumable (``Bench.run(..., resume=True)``);
    ``wait()`` returns its :class:`RunResult` or raises what stopped it. A KeyboardInterrupt
    (a notebook's interrupt button) during ``wait()`` stops the run, waits for the rig to be
    safe, and is raised again."""

    def __init__(self, target, path: Path) -> None:
        self.path = path
        self._commands = _Commands()
        self._result: RunResult | None = None
        self._error: BaseException | None = None
        self._state = "running"  # "paused" between the engine's pause and resume events
        self._changed = threading.Condition()
        # waited on instead of Thread.join: a join interrupted by Ctrl-C marks the thread
        # stopped in CPython <= 3.12, and a second join would return while it still runs
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._main, args=(target,), daemon=True,
                                        name=f"snapbench run {path.name}")
        self._thread.start()

    def _main(self, target) -> None:
        try:
            self._result = target(self._commands, self._on_event)
        except BaseException as e:  # noqa: BLE001 - handed to wait(), in the caller's thread
            self._error = e
        finally:
            self._done.set()
            with self._changed:
                self._state = "ended"
                self._changed.notify_all()

    def _on_event(self, ev: dict) -> None:
        if ev["type"] in ("pause", "resume"):
            with self._changed:
                self._state = "paused" if ev["type"] == "pause" else "running"
                self._changed.notify_all()

    @property
    def state(self) -> str:
        """"running", "paused" (at a checkpoint, the rig safe) or "ended"."""
        return self._state

    @property
    def running(self) -> bool:
        return not self._done.is_set()

    def pause(self, wait: bool = True, timeout: float | None = None) -> bool:
        """Pause at the next checkpoint (the rig is made safe while paused); with ``wait``,
        return once it has paused (True) or ended first (False)."""
        self._commands.put("pause")
        if not wait:
            return False
        with self._changed:
            self._changed.wait_for(lambda: self._state != "running", timeout)
            return self._state == "paused"

    def resume(self, wait: bool = True, timeout: float | None = None) -> None:
        """Continue a paused run; with ``wait``, return once it runs again (or has ended),
        so that a ``pause()`` right after it waits for the next checkpoint."""
        self._commands.put("resume")
        if wait:
            with self._changed:
                self._changed.wait_for(lambda: self._state != "paused", timeout)

    def stop(self) -> None:
        """Abort safely at once; the file keeps every sealed cycle and can be resumed."""
        self._commands.put("abort")

    def wait(self, timeout: float | None = None) -> RunResult:
        """The run's result once it has ended (TimeoutError after ``timeout`` s). A run that
        was stopped or paused to the end returns status "aborted"; a fault raises its
        :class:`InstrumentError` (the rig left safe)."""
        try:
            self._done.wait(timeout)
        except KeyboardInterrupt:
            self.stop()
            self._settle()
            raise
        if not self._done.is_set():
            raise TimeoutError(f"{self.path}: still running after {timeout} s")
        if self._error is not None:
            if isinstance(self._error, KeyboardInterrupt):  # stop(): an abort, not an error
                return RunResult(self.path, "aborted", None)
            raise self._error
        assert self._result is not None
        return self._result

    def _settle(self) -> None:
        """Wait until the stopped run has left the rig safe and closed its file, whatever
        further interrupts arrive meanwhile (the stop is at the next step: moments)."""
        while True:
            try:
                self._done.wait()
                return
            except KeyboardInterrupt:
                continue


class Bench:
    """A rig (the built-in simulated one, ``"sim"``, or a rig config TOML file), as a
    context manager: on leaving it, by any exit, a run still going is stopped safely and
    waited for. Each run connects the instruments and leaves them safe and closed when it
    ends, as `snapbench run` does.

    ``sim_actuator`` (e.g. ``"pmax=13.3kPa pmin=4.3kPa"``), ``world`` (``"paper"``: the
    actuator built from that world's truth at the run's ``actuator`` geometry) and ``faults``
    (``["disconnect@300"]``) apply to the simulated rig only, as the CLI's options of the same
    names. ``operator`` is recorded in every run file."""

    def __init__(self, rig: str | Path = "sim", *, sim_actuator: str | None = None,
                 world: str | None = None, faults: Sequence[str] = (),
                 operator: str | None = None) -> None:
        from .instruments.config import load

        self.config = load(str(rig))
        self.sim_actuator, self.world = sim_actuator, world
        self.faults, self.operator = list(faults), operator
        self._handles: list[RunHandle] = []

    def __enter__(self) -> "Bench":
        return self

    def __exit__(self, *exc) -> None:
        for h in self._handles:
            if h.running:
                h.stop()
                h._settle()

    def start(self, protocol: str, out: str | Path, *, resume: bool = False,
              actuator: str | None = None, answers: dict | None = None, notes: str = "",
              live: bool = False, progress: bool = False, **params: Any) -> RunHandle:
        """Start ``protocol`` (`snapbench run --help` lists them) into run file ``out`` in a
        background thread and return its handle. ``params`` are the protocol's parameters
        (its dataclass's fields, e.g. ``cycles=3, rate_ul_s=50`` for ``"pv"``); every
        operator prompt is confirmed unless ``answers`` (prompt key -> bool) says otherwise.
        ``resume``: continue the crashed or stopped run ``out`` from its last checkpoint.
        ``live``: show it in the live window. Every check (parameters, actuator, prompts,
        the file) is made here, before anything moves: InputError."""
        target = self._prepare(protocol, Path(out), resume=resume, actuator=actuator,
                               answers=answers, notes=notes, live=live, progress=progress,
                               params=params)
        h = RunHandle(target, Path(out))
        self._handles.append(h)
        return h

    def run(self, protocol: str, out: str | Path, **kw: Any) -> RunResult:
        """:meth:`start` and :meth:`RunHandle.wait`: the run to its end. A KeyboardInterrupt
        stops it safely at once (the file stays resumable) and is raised again."""
        return self.start(protocol, out, **kw).wait()

    def _prepare(self, kind: str, out: Path, *, resume, actuator, answers, notes, live,
                 progress, params):
        from .protocols import registry
        from .protocols.engine import Answers
        from .protocols.preparation import actuator_record, sim_setup, with_stroke
        from .protocols.runner import run_protocol
        from .records.actuators import Actuator

        proto = registry.get(kind)
        if resume and not out.exists():
            raise InputError(f"resume {out}: no such run file")
        if not resume and out.exists():
            raise InputError(f"{out} exists: choose another name or resume it")
        fields = {f.name for f in dataclasses.fields(proto.params)}
        unknown = sorted(set(params) - fields)
        if unknown:
            raise InputError(f"{kind} has no parameter {unknown[0]!r}; its parameters: "
                             f"{', '.join(sorted(fields))}")
        meta = actuator_record([actuator] if actuator else [])
        sim_options, simulated = sim_setup(self.config, self.sim_actuator, self.faults,
                                           world=self.world, actuator=Actuator.from_json(meta))
        try:
            p = with_stroke(proto.params(**params), simulated)
            p.check()
        except (TypeError, ValueError) as e:
            raise InputError(f"{kind}: {e}") from None
        script = {k: bool(v) for k, v in (answers or {}).items()}
        unknown = sorted(set(script) - set(proto.prompts))
        if unknown:
            raise InputError(f"{kind} has no prompt {unknown[0]!r}; its prompts: "
                             f"{', '.join(sorted(proto.prompts))}")
        ans = Answers(yes=True, script=script)
        link = None
        if live:
            from .live.launch import start

            link = start(print)

        def target(commands: _Commands, on_event) -> RunResult:
            controls = [commands, *([link] if link is not None else [])]
            try:
                o = run_protocol(proto, out, self.config, p, answers=ans,
                                 sim_options=sim_options, actuator_meta=meta,
                                 simulated_meta=simulated, operator=self.operator,
                                 notes=notes, resume=resume, progress=progress,
                                 sinks=[on_event, *([link] if link is not None else [])],
                                 controls=controls)
            finally:
                if link is not None:
                    link.finish()
            return RunResult(o.path, o.status, o.analysis, o.already_finished)

        return target


def read_run(path: str | Path) -> Run:
    """A run file as far as it can be trusted (:class:`..records.runfile.Run`): ``samples``
    (a dict of arrays: ``t_s`` s, ``volume_ul`` µL, ``p_kpa`` kPa, ``direction``,
    ``cycle``, ``phase``, ...), ``measurement()`` (the measurement's rows only),
    ``events``, ``analysis``, ``attrs``, ``to_dataframe()`` (pandas, the ``pandas`` extra).
    RunFileError for a file that is not one."""
    from .records import runfile

    return runfile.read(path)


def analyze(path: str | Path) -> dict:
    """The analysis the run's protocol defines (a PV run: p_max, p_min in kPa with their
    spread over the cycles, the averaged curve, G from the initial slope), as `snapbench
    analyze --json` prints it. AnalysisError where the record does not allow one."""
    from .protocols.runner import analyze_run

    return analyze_run(path)


def plot(run: str | Path | Run, ax=None):
    """The run's figure (as `snapbench figure` draws it) into matplotlib axes ``ax`` (one
    Axes; a sequence for the figures with several panels: 2 for sweep and load, 3 for
    fatigue); without ``ax``, a new figure (pyplot). Returns the figure."""
    from .protocols import registry

    if not isinstance(run, Run):
        run = read_run(run)
    kind = run.attrs.get("protocol")
    proto = registry.get("pv" if kind == "import" else kind)
    analysis = run.analysis or proto.analyze(run)
    if ax is None:
        import matplotlib.pyplot as plt

        n = {"sweep": 2, "load": 2, "fatigue": 3}.get(proto.name, 1)
        fig, axes = plt.subplots(1, n, figsize=(6.4 * n, 4.4), constrained_layout=True)
        ax = axes
    return proto.figure(run, analysis, ax)


def list_protocols() -> dict[str, str]:
    """Every protocol this snapbench runs: name -> title."""
    from .protocols import registry

    return {name: p.title for name, p in registry.all_protocols().items()}


def chart(calibration: str | Path | None = None, material: str = "pdms"):
    """The selection chart (:class:`..design.chart.Chart`; ``value(name, theta_deg,
    ts_over_ro)``, p/G), or with ``calibration`` (a CAL.json from `design calibrate`) the
    chart it calibrates for ``material``."""
    from .design.chart import Chart

    base = Chart.load()
    if calibration is None:
        return base
    from .design.calibration import Calibration

    return Calibration.load(calibration).chart(base, material)


def query(theta_deg: float, ts_over_ro: float, calibration: str | Path | None = None,
          material: str = "pdms") -> dict:
    """p_max/G and p_min/G at one geometry with their standard deviations (0 on the model's
    chart), as `snapbench design query --json`; InputError outside the chart's region."""
    import math

    c = chart(calibration, material)
    out = {}
    for q in ("p_max", "p_min"):
        v = float(c.value(q, theta_deg, ts_over_ro))
        if not math.isfinite(v):
            raise InputError(f"theta {theta_deg:g} deg, t_s/r_o {ts_over_ro:g}: outside the "
                             "chart's region")
        out[f"{q}_over_g"] = v
        out[f"{q}_over_g_sd"] = float(c.sd(q, theta_deg, ts_over_ro))
    out["calibrated"] = calibration is not None
    return out


def design_sequence(notes: str | Iterable[str], max_solutions: int = 10):
    """The threshold orderings (s_max, s_min) that play a melody (S7.3; notes as
    ``"B4 B4 C5"`` or a list), :class:`..design.sequence.solver.SolveResult`: ``solutions``
    (each with ``s_max``, ``s_min``), ``count``. DesignError (an InputError) for a melody
    beyond the solver."""
    from .design.sequence import solver
    from .design.sequence.melodies import parse_notes

    seq = parse_notes(notes) if isinstance(notes, str) else list(notes)
    return solver.solve(seq, max_solutions=max_solutions)


def design_actuators(notes: str | Iterable[str], *, material: str = "pdms",
                     supply_kpa: float = 60.0, gap_kpa: float = 1.8,
                     calibration: str | Path | None = None) -> dict:
    """The actuators that play a melody (S8, as `snapbench design actuators`): the first
    ordering the solver finds, its thresholds placed on the chart (calibrated with
    ``calibration``) at least ``gap_kpa`` apart below ``supply_kpa``, every p_min at least
    ``gap_kpa``/2 above 0 kPa (so that the valve, which makes no vacuum, can reset it: what
    :func:`play` needs). Returns ``{"s_max",
    "s_min", "g_kpa", "actuators"}``, each actuator with ``name``, ``p_max_kpa``,
    ``p_min_kpa``, ``theta_deg``, ``ts_over_ro``. InputError where none can be."""
    from .design.demonstrator import MATERIALS, design_actuators as place
    from .design.sequence import solver

    if material not in MATERIALS:
        raise InputError(f"material {material!r}: one of {', '.join(sorted(MATERIALS))}")
    res = design_sequence(notes, max_solutions=1)
    if not res.feasible:
        raise InputError("the melody cannot be played by any ordering of thresholds"
                         + (f": {why}" if (why := solver.explain_unplayable(res.sequence))
                            else ""))
    sol = res.solutions[0]
    g = MATERIALS[material]
    acts = place(chart(calibration, material), sol.s_max, sol.s_min, g,
                 supply_kpa=supply_kpa, gap_kpa=gap_kpa, p_min_floor_kpa=gap_kpa / 2)
    return {"s_max": sol.s_max, "s_min": sol.s_min, "g_kpa": g, "actuators": acts}


def play(notes: str | Iterable[str], actuators, *, gap_kpa: float = 1.8,
         supply_kpa: float = 60.0) -> list:
    """The notes the hysteron model (S7.1) sounds when the signal for ``notes`` is played on
    ``actuators`` (each with ``name``, ``p_max_kpa``, ``p_min_kpa``: designed or measured):
    the preparation's notes, then the performance's. InputError where their orderings play
    no signal for the melody or their thresholds are too close to separate."""
    from .design.performance import Measured, Refused, place_levels
    from .design.sequence.hysteron import simulate
    from .design.sequence.melodies import parse_notes
    from .design.sequence.signal import make_signal

    seq = parse_notes(notes) if isinstance(notes, str) else list(notes)
    by = {a.name: a for a in actuators}
    missing = sorted(set(seq) - set(by))
    if missing:
        raise InputError(f"no actuator for note {missing[0]!r}")
    used = list(dict.fromkeys(seq))
    th = {n: Measured(by[n].p_max_kpa, by[n].p_min_kpa) for n in used}
    s_max = sorted(used, key=lambda n: th[n].p_max)
    s_min = sorted(used, key=lambda n: th[n].p_min)
    sig = make_signal(seq, s_max, s_min)  # DesignError (an InputError) if they play none
    try:
        levels = place_levels([*sig.preparation, *sig.performance], th, gap_kpa=gap_kpa,
                              high_kpa=supply_kpa)
    except Refused as e:
        raise InputError(str(e)) from None
    sim = simulate([th[n].p_max for n in used], [th[n].p_min for n in used], [0.0, *levels],
                   names=used)
    return list(sim.notes)
