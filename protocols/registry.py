"""The protocols the engine can run, found by name.

Each protocol module of this package defines ``PROTOCOL``, a :class:`Protocol`: its parameters,
its plan, its prompts, how a finished run file is analysed and which figure it draws. The run
engine, the runner, ``snapbench analyze`` and ``snapbench figure`` go through this table, so a
new protocol is one module here, its pure analysis in ``analysis/`` and one CLI module.
"""

from __future__ import annotations

import importlib
import pkgutil
from dataclasses import dataclass
from typing import Any, Callable

from ..errors import InputError


@dataclass(frozen=True)
class Protocol:
    """What the runner needs to know of one protocol.

    * ``params``: a dataclass with ``check()`` (ValueError) and ``as_dict()``;
    * ``plan(params, resume)``: the generator of engine messages; ``resume`` is the last
      checkpoint's state ({} if none) or None for a new run;
    * ``prompt_keys(params, resume)``: the prompts the plan will ask, for answer checks;
    * ``prompts``: every prompt key -> text (what an answer file may name);
    * ``analyze(run)``: a finished run (:class:`runfile.Run`) -> JSON-able dict;
    * ``figure(run, analysis, path)``: draws the paper's figure for the run;
    * ``progress_steps(params, pump_ul_per_step, resume)``: measurement steps, for the bar;
    * ``resumable``: whether ``--resume`` may continue it;
    * ``resume_state(run)``: (the state a crashed run's plan continues from, more options for
      a simulated rig, the latest clock time the run's record reaches beyond its samples and
      events, or None); default: the last checkpoint, nothing more;
    * ``motor_prompts``: the prompts nobody needs to answer where the rig config names a
      motorised stopcock.
    """

    name: str
    title: str
    params: type
    plan: Callable[..., Any]
    prompt_keys: Callable[[Any, dict | None], list[str]]
    prompts: dict
    analyze: Callable[[Any], dict]
    figure: Callable[[Any, dict, str], None]
    progress_steps: Callable[[Any, float, dict | None], int] | None = None
    resumable: bool = True
    resume_state: Callable[[Any], tuple[dict, dict, float | None]] | None = None
    motor_prompts: tuple = ()  # prompts a motorised stopcock answers ([stopcock] motor_pin)


def stored_params(run, params_cls, what: str = "a valid plan"):
    """A run file's parameters as ``params_cls``, checked; AnalysisError for parameters that
    do not make one (a damaged or foreign file)."""
    from ..analysis.thresholds import AnalysisError

    stored = {k: v for k, v in run.parameters.items() if k in params_cls.__dataclass_fields__}
    try:
        p = params_cls(**stored)
        p.check()
    except (TypeError, ValueError) as e:
        raise AnalysisError(f"the run's parameters do not describe {what} ({e})") from None
    return p


def all_protocols() -> dict[str, Protocol]:
    """Every protocol module's PROTOCOL, by name."""
    from . import __path__ as folder

    out = {}
    for name in sorted(m.name for m in pkgutil.iter_modules(folder)):
        mod = importlib.import_module(f"{__package__}.{name}")
        proto = getattr(mod, "PROTOCOL", None)
        if isinstance(proto, Protocol):
            out[proto.name] = proto
    return out


def get(name: str) -> Protocol:
    """The protocol called ``name``; InputError naming the known ones otherwise."""
    protos = all_protocols()
    if name not in protos:
        raise InputError(f"unknown protocol {name!r}: this snapbench runs "
                         f"{', '.join(sorted(protos))}")
    return protos[name]
