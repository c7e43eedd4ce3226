"""Composition root of a run: rig + run file + engine + plan + analysis."""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from ..analysis.thresholds import AnalysisError
from .. import __version__
from ..errors import InputError
from ..instruments.config import RigConfig
from ..instruments.rig import open_rig
from ..records.actuators import described

from ..records import runfile
from . import registry
from .engine import Answers, Engine, Limits
from .pv import PVParams


def analyze_run(path: str | Path) -> dict:
    """The analysis a run file's protocol defines (PV: thresholds and the averaged curve)."""
    run = runfile.read(path)
    kind = run.attrs.get("protocol")
    proto = registry.get("pv" if kind == "import" else kind)
    try:
        return proto.analyze(run)
    except AnalysisError as e:
        raise AnalysisError(f"{path}: {e}") from None


class ProgressSink:
    """Console progress (tqdm, on stderr): preconditioning as a count of steps and cycles (its
    length is not known in advance), then the measurement with rate and ETA; a fatigue
    campaign's loading as cycles of the campaign's total."""

    def __init__(self, total_steps: int, enabled: bool = True) -> None:
        from tqdm import tqdm

        self.total = total_steps
        self.bar = tqdm(total=None, unit="step", desc="preparing", disable=not enabled,
                        file=sys.stderr, dynamic_ncols=True)
        self.phase = None

    def __call__(self, ev: dict) -> None:
        if ev["type"] == "sample":
            if ev["phase"] != self.phase:
                after_loading = self.phase == "load"
                self.phase = ev["phase"]
                if after_loading or self.phase == 0:
                    self.bar.reset()
                    self.bar.initial, self.bar.unit = 0, "step"
                    self.bar.set_postfix()
                    self.bar.total = self.total if self.phase == 0 else None  # reset keeps it
                self.bar.set_description("PV" if self.phase == 0 else "preconditioning")
            self.bar.update(1)
        elif ev["type"] == "stroke_end":
            self.bar.set_postfix(cycle=ev["cycle"] + 1)
        elif ev["type"] == "loading_progress":
            if self.phase != "load":
                self.phase = "load"
                self.bar.reset(total=ev["planned"] or None)
                self.bar.initial = ev["cycle"]  # the rate and ETA count from here
                self.bar.set_description("loading")
                self.bar.unit = "cycle"
            self.bar.n = ev["cycle"]
            self.bar.set_postfix(top=f"{ev['high_kpa']:.1f} kPa", refresh=False)
            self.bar.refresh()

    def close(self) -> None:
        self.bar.close()


@dataclass
class RunOutcome:
    path: Path
    status: str
    analysis: dict | None
    already_finished: bool = False  # a --resume of a run that had ended: nothing was run


def run_pv(out: str | Path, config: RigConfig, params: PVParams, **kw) -> RunOutcome:
    """Run S3.2 on the configured rig into ``out`` (see :func:`run_protocol`)."""
    return run_protocol(registry.get("pv"), out, config, params, **kw)


def run_protocol(proto, out: str | Path, config: RigConfig, params, *, answers: Answers,
                 sim_options: dict | None = None, actuator_meta: dict | None = None,
                 simulated_meta: dict | None = None, operator: str | None = None,
                 notes: str = "", resume: bool = False, progress: bool = True,
                 sinks=(), controls=(), say=None) -> RunOutcome:
    """Run ``proto`` (a :class:`registry.Protocol`) on the configured rig into ``out``;
    analyse it when complete. ``sinks`` get the engine's events, ``controls`` may pause,
    resume and abort it (:class:`engine.Control`; the live window is both).

    With ``resume``, ``out`` is a run that crashed or stopped: it is rebased (a crash image is
    kept as ``*.crashed.h5``; the stroke after the last checkpoint is marked superseded) and
    continued in place as its next attempt, from the last checkpoint, with the clock running on
    from the last row. A simulated actuator keeps its conditioning: it is given the volume
    history the file records. A finished run is not run again (``already_finished``).

    ``say(line)``, once the rig is connected: which of its instruments are simulations.
    ``actuator_meta``: the run file's ``actuator`` record (what the bench knows);
    ``simulated_meta``: its ``simulated`` attribute (a simulated actuator's truth, the
    simulated rig only); ``operator``: who ran it.
    """
    out = Path(out)
    lock = runfile.LockFile(out)
    lock.acquire()
    try:
        checkpoint = None
        clock_start = 0.0
        if resume:
            run = runfile.read(out)
            kind = run.attrs.get("protocol")
            if kind != proto.name or not proto.resumable:
                raise runfile.RunFileError(
                    f"{out}: a {kind!r} run file; `run {proto.name} --resume` continues "
                    f"{proto.name} runs only" + (f" (use `run {kind} --resume`)"
                                                 if kind in registry.all_protocols() else ""))
            if run.finished:
                if run.damage:
                    raise runfile.RunFileError(
                        f"{out}: says it finished ({run.status}) but is damaged ({run.damage}); "
                        "it cannot be continued; `snapbench analyze` reads what can be trusted")
                return RunOutcome(out, run.status, run.analysis, already_finished=True)
            down_s = max(0.0, time.time() - out.stat().st_mtime)
            params = _stored_params(proto, params, run.parameters)
            _check_answers(proto, params, answers, resume_from=run.checkpoint, config=config)
            run = runfile.rebase(out)
            checkpoint, sim_more, t_more = (proto.resume_state(run) if proto.resume_state
                                            else (run.checkpoint, {}, None))
            t_last = max([0.0, *run.samples["t_s"][-1:], *[e["t_s"] for e in run.events[-1:]],
                          *([t_more] if t_more is not None else [])])
            clock_start = float(t_last) + max(1.0, down_s)
            if config.simulated:
                # the same physical actuator: the one the run began with, and it has been
                # through every stroke on record
                sim_options = {**(sim_options or {}), "history_ul": run.samples["volume_ul"],
                               "history_t_s": run.samples["t_s"],
                               "history_p_kpa": run.samples["p_kpa"], **sim_more}
                stored = _stored_actuator(run)
                if stored is not None:
                    sim_options["actuator"] = stored
        else:
            params.check()
            _check_answers(proto, params, answers, resume_from=None, config=config)
        rig = open_rig(config, sim_options=sim_options, clock_start_s=clock_start)
        simulated = config.simulated_instruments()
        if say is not None and simulated:
            say(f"SIM  {', '.join(simulated)}: "
                + ("the built-in simulated rig" if config.simulated else "a simulated DAQ")
                + "; nothing recorded here is measured on hardware")
        try:
            if resume:
                writer = runfile.RunWriter.append_to(out)
            else:
                calib = {"transducer_gain_kpa_per_v": config.transducer.gain_kpa_per_v,
                         "transducer_offset_v": config.transducer.offset_v,
                         "pump_ul_per_step": config.pump.ul_per_step}
                extra = {"operator": operator or "unknown"}
                if simulated_meta:
                    extra["simulated"] = json.dumps(simulated_meta, default=str)
                writer = runfile.RunWriter(out, protocol=proto.name,
                                           parameters=params.as_dict(), rig=config.snapshot(),
                                           calibration=calib, actuator=actuator_meta or {},
                                           notes=notes, extra_attrs=extra)
            try:
                writer.event(rig.clock.now(), "attempt", attempt=writer.attempt,
                             checkpoint=checkpoint or {}, software=__version__)
                steps = (proto.progress_steps(params, config.pump.ul_per_step, checkpoint)
                         if proto.progress_steps else None)
                bar = ProgressSink(steps, enabled=progress and sys.stderr.isatty())
                engine = Engine(rig, writer, answers=answers, limits=Limits(),
                                sinks=[bar, *sinks], controls=controls,
                                complete_status="resumed" if writer.attempt else "complete")
                engine.emit({"type": "run", "t_s": rig.clock.now(), "protocol": proto.name,
                             "actuator": described(writer.f.attrs.get("actuator", "{}")),
                             "title": proto.title, "params": params.as_dict(),
                             "steps": steps, "ul_per_step": config.pump.ul_per_step,
                             "path": str(out), "attempt": writer.attempt})
                try:
                    status = engine.run(proto.plan(params, checkpoint))
                finally:
                    bar.close()
            except BaseException:
                if not writer.closed:  # stopped before the engine took over (a Ctrl-C)
                    writer.close("aborted")
                raise
        finally:
            rig.close()
        result = None
        if status in runfile.FINISHED:
            result = analyze_run(out)
            runfile.write_analysis(out, result)
        return RunOutcome(out, status, result)
    finally:
        lock.release()


def _stored_actuator(run):
    """The simulated actuator a run file says it began with, or None: the ``simulated``
    attribute's curve (an older file kept it in ``actuator.simulated``)."""
    from ..mocks.rig import actuator_from_keys

    kw = None
    for attr, key in (("simulated", "curve"), ("actuator", "simulated")):
        try:
            meta = json.loads(run.attrs.get(attr, "{}"))
        except ValueError:
            continue
        kw = meta.get(key) if isinstance(meta, dict) else None
        if kw is not None:
            break
    return None if kw is None else actuator_from_keys(kw)


def _stored_params(proto, given, stored: dict):
    """A resume runs with the parameters its run file was started with."""
    fields = given.as_dict()
    params = proto.params(**{**fields, **{k: v for k, v in stored.items() if k in fields}})
    params.check()
    return params


def _check_answers(proto, params, answers: Answers, resume_from: dict | None,
                   config: RigConfig) -> None:
    """Fail before the run, not at its third prompt: every prompt the plan will ask must have
    an answer when nobody is at the keyboard (a motorised stopcock answers its own)."""
    keys = proto.prompt_keys(params, resume_from)
    if config.stopcock.motor_pin is not None:
        keys = [k for k in keys if k not in proto.motor_prompts]
    missing = answers.missing(keys)
    if missing:
        raise InputError(f"the run would stop at the prompt {missing[0]!r}: nobody can answer "
                         "it here; pass --yes, answer it in the --answers file, or run in a "
                         "terminal")
