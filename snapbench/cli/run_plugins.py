"""`snapbench run NAME` for the protocols installed packages register (docs/protocols.md):
a command each, with the options every run has and one per field of the protocol's
parameters dataclass (its name with dashes, its type from its default, its help from the
field's ``metadata["help"]``)."""

from __future__ import annotations

import dataclasses
import inspect
import json

import click

from .common import BadInput, parse_list, run
from .running import execute, run_options

_TYPES = {int: int, float: float, str: str}


def _option(f: dataclasses.Field):
    default = (f.default if f.default is not dataclasses.MISSING
               else f.default_factory() if f.default_factory is not dataclasses.MISSING
               else None)
    flag = "--" + f.name.replace("_", "-")
    meta = dict(f.metadata or {})
    text = meta.get("help", "")
    if isinstance(default, bool):
        return click.option(f"{flag}/--no-{flag[2:]}", f.name, default=default,
                            show_default=True, help=text)
    if isinstance(default, (tuple, list)):
        return click.option(flag, f.name, default=",".join(map(str, default)),
                            show_default=True, help=text + " (comma-separated numbers)")
    return click.option(flag, f.name, default=default, show_default=default is not None,
                        type=_TYPES.get(type(default), str), help=text)


def _show(res, as_json, path) -> None:
    if res is None:
        click.echo(f"run ended without analysis: {path}")
        return
    if as_json:
        click.echo(json.dumps(res))
        return
    for k, v in res.items():
        if isinstance(v, (int, float, str)) or v is None:
            click.echo(f"{k} = {v:.6g}" if isinstance(v, float) else f"{k} = {v}")
    click.echo(f"run file: {path}")
    click.echo(f"reanalyse: snapbench analyze {path} --json")


def _command(proto):
    fields = dataclasses.fields(proto.params)
    reserved = {p.name for p in run_options(lambda **kw: None).__click_params__}
    clash = sorted({f.name for f in fields} & reserved)
    if clash:
        click.echo(f"warning: protocol plugin {proto.name!r} ({proto.plugin}) not loaded: "
                   f"its parameter {clash[0]!r} is one of every run's options", err=True)
        return None
    tuples = {f.name for f in fields
              if isinstance(f.default if f.default is not dataclasses.MISSING else
                            f.default_factory() if f.default_factory is not dataclasses.MISSING
                            else None, (tuple, list))}

    def cmd(**kw):
        own = {f.name: kw.pop(f.name) for f in fields}
        for name in tuples:
            own[name] = parse_list(own[name], "--" + name.replace("_", "-"), "")

        def params_of(cfg):
            try:
                return proto.params(**own)
            except TypeError as e:
                raise BadInput(f"{proto.name}: {e}") from None

        execute(proto.name, params_of, _show, **kw)

    cmd.__doc__ = (f"{proto.title} (a plugin: {proto.plugin}).\n\n"
                   + inspect.cleandoc(proto.params.__doc__ or "")
                   + "\n\nExit status: 0 done, 1 stopped by a fault or the operator (the data "
                     "so far is kept; --resume continues it), 2 bad input.")
    for f in reversed(fields):
        cmd = _option(f)(cmd)
    cmd = run_options(cmd)
    return run.command(proto.name, short_help=f"{proto.title} (plugin: {proto.plugin}).")(cmd)


def _register() -> None:
    from ..protocols import registry

    for proto in registry.plugins(registry.builtin_names()):  # built-ins have their own
        _command(proto)


_register()
