"""The ``snapbench`` command line: one module per command group, each a thin layer over the
library. Every module of this package is imported here, so a new one (a protocol's
``run_<kind>.py``, say) registers its commands by existing.

Exit status: 0 success, 1 "no solution exists" or a stop, 2 bad input (one line on stderr,
no traceback).
"""

from __future__ import annotations

import os
import signal
import sys
import threading


def _interrupted_while_loading(signum, frame):
    # Ctrl-C while the imports below run (about a second on a loaded machine), before main()
    # can catch it: nothing has been opened yet, so the one line and status 130 are all
    sys.stderr.write("interrupted\n")
    sys.stderr.flush()
    os._exit(130)


_loading = (threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler)
if _loading:
    signal.signal(signal.SIGINT, _interrupted_while_loading)

import contextlib  # noqa: E402
import importlib  # noqa: E402
import pkgutil  # noqa: E402

import click  # noqa: E402

from ..errors import InputError, one_line
from ..instruments.base import InstrumentError
from .common import EXIT_BAD_INPUT, cli

for _m in sorted(m.name for m in pkgutil.iter_modules(__path__)):
    if _m != "__main__":
        importlib.import_module(f"{__name__}.{_m}")
if _loading:  # loaded: Ctrl-C is a KeyboardInterrupt again, which main() turns into one line
    signal.signal(signal.SIGINT, signal.default_int_handler)


def main(argv: list[str] | None = None) -> None:
    """The ``snapbench`` command: every way it can end is one line on stderr and a status.

    0 success; 1 no solution, a hardware fault or an internal error; 2 bad input (anything
    read from outside: options, files, configs, bytes from a board); 130 interrupted.
    ``SNAPBENCH_DEBUG=1`` shows the traceback of an internal error.
    """
    args = sys.argv[1:] if argv is None else list(argv)
    try:
        # make_context and invoke, not cli.main: click's main turns a closed pipe into exit 1
        with cli.make_context("snapbench", args) as ctx:
            cli.invoke(ctx)
        rc = 0
    except click.exceptions.Exit as e:
        rc = e.exit_code
    except click.UsageError as e:
        if type(e).__name__ == "NoArgsIsHelpError":  # bare `snapbench`: the help is the answer
            click.echo(e.format_message())
            sys.exit(0)
        where = f" (see: {e.ctx.command_path} --help)" if e.ctx is not None else ""
        click.echo(f"error: {one_line(e.format_message())}{where}", err=True)
        rc = EXIT_BAD_INPUT
    except click.ClickException as e:
        e.show()
        rc = e.exit_code
    except (click.Abort, KeyboardInterrupt):
        click.echo("interrupted", err=True)
        rc = 130
    except BrokenPipeError:
        # the reader of our output went away (`| head`): not an error of ours
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        rc = 0
    except InputError as e:
        click.echo(f"error: {one_line(str(e))}", err=True)
        rc = EXIT_BAD_INPUT
    except InstrumentError as e:
        click.echo(f"fault: {one_line(str(e))} (rig left safe)", err=True)
        rc = 1
    except Exception as e:  # noqa: BLE001 - the last line of defence against a traceback
        if os.environ.get("SNAPBENCH_DEBUG"):
            raise
        click.echo(f"internal error: {type(e).__name__}: {one_line(str(e))} (a bug in snapbench; "
                   "SNAPBENCH_DEBUG=1 shows the traceback)", err=True)
        rc = 1
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    sys.exit(rc or 0)
