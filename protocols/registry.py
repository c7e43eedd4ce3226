"""The protocols the engine can run, found by name.

Each protocol module of this package defines ``PROTOCOL``, a :class:`Protocol`: its parameters,
its plan, its prompts, how a finished run file is analysed and which figure it draws. The run
engine, the runner, ``snapbench analyze`` and ``snapbench figure`` go through this table, so a
new protocol is one module here, its pure analysis in ``analysis/`` and one CLI module.

A lab's own package adds protocols without touching this one: an entry point in the group
``snapbench.protocols`` (:data:`ENTRY_POINTS`) naming a :class:`Protocol` or a module with
``PROTOCOL`` (docs/protocols.md). A plugin that fails to load costs one warning line on
stderr; everything else works.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
from dataclasses import dataclass
from typing import Any, Callable

from ..errors import InputError, one_line

ENTRY_POINTS = "snapbench.protocols"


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
    plugin: str | None = None  # the distribution that provides it; None: built in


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


_TABLE: dict[str, Protocol] | None = None


def all_protocols() -> dict[str, Protocol]:
    """Every protocol, by name: this package's modules' PROTOCOL, then the installed
    plugins' (a plugin may not take a built-in name). Loaded once per process."""
    global _TABLE
    if _TABLE is not None:
        return _TABLE
    from . import __path__ as folder

    out = {}
    for name in sorted(m.name for m in pkgutil.iter_modules(folder)):
        mod = importlib.import_module(f"{__package__}.{name}")
        proto = getattr(mod, "PROTOCOL", None)
        if isinstance(proto, Protocol):
            out[proto.name] = proto
    for proto in plugins(builtin_names()):
        out[proto.name] = proto
    _TABLE = out
    return out


_PLUGINS: list[Protocol] | None = None


def builtin_names() -> set[str]:
    """The names no plugin may take: this package's modules (each built-in protocol is the
    module of its name), found without importing them."""
    from . import __path__ as folder

    return {m.name for m in pkgutil.iter_modules(folder)}


def plugins(taken: set) -> list[Protocol]:
    """The protocols installed packages register (entry points), none with a name in
    ``taken`` (the built-in ones); one warning line for each that cannot be used. Loaded
    once per process, without the built-in protocols (the CLI asks at every start)."""
    global _PLUGINS
    if _PLUGINS is not None:
        return _PLUGINS
    from dataclasses import replace
    from importlib.metadata import entry_points

    found = []
    for ep in sorted(entry_points(group=ENTRY_POINTS), key=lambda e: e.name):
        dist = getattr(ep.dist, "name", None) or ep.value
        try:
            obj = ep.load()
            proto = obj if isinstance(obj, Protocol) else getattr(obj, "PROTOCOL", None)
            if not isinstance(proto, Protocol):
                raise TypeError(f"{ep.value} is not a snapbench Protocol")
            if proto.name in taken:
                raise ValueError(f"its name {proto.name!r} is taken")
        except Exception as e:  # noqa: BLE001 - a broken plugin must not break the suite
            sys.stderr.write(f"warning: protocol plugin {ep.name!r} ({dist}) not loaded: "
                             f"{type(e).__name__}: {one_line(str(e), 200)}\n")
            continue
        taken = taken | {proto.name}
        found.append(replace(proto, plugin=dist))
    _PLUGINS = found
    return found


def get(name: str) -> Protocol:
    """The protocol called ``name``; InputError naming the known ones otherwise (a run file
    of a plugin that is not installed here says so)."""
    protos = all_protocols()
    if name not in protos:
        raise InputError(f"unknown protocol {name!r} (not built in, and no installed plugin "
                         f"provides it): this snapbench runs {', '.join(sorted(protos))}")
    return protos[name]
