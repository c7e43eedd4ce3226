"""What comes from outside is untrusted: one error type for it, one way to read it.

Files (CSV, simulation JSON, run files, MIDI, rig and answer configs), bytes from a board and
command-line values either become data or an :class:`InputError` naming what was wrong. The CLI
prints an InputError as one line and exits with status 2: never a traceback, never a hang.

* :func:`read_text` reads a text file as UTF-8 with a size limit, naming the first bad byte;
* :func:`untrusted` wraps a reader so that anything it raises becomes an InputError;
* :func:`bounded` runs a call that could block on damaged input (opening a corrupt HDF5 file)
  in a child process with a time limit, and turns a hang or a crash into an InputError.
"""

from __future__ import annotations

import math

import functools
import os
import pickle
import select
import signal
import time
from pathlib import Path
from typing import Callable, TypeVar

T = TypeVar("T")

MAX_TEXT_BYTES = 256 * 1024 * 1024  # a text input larger than this is not a PV record


class InputError(ValueError):
    """Input that cannot be used (a file, bytes from a board, a config, an option value).

    The message is one line that names the input, what is wrong and, where it helps, the fix.
    """

    def __init__(self, message: str) -> None:
        super().__init__(one_line(message))


def read_number(text, what: str, *, example: str = "") -> float:
    """The finite number ``text`` spells (a value from outside: an option, a spec, a file).

    InputError naming ``what`` otherwise: a string ``float`` refuses ("40e", "0.001.001",
    "-"), NaN and infinities ("1e999" included)."""
    try:
        value = float(str(text).strip())
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise InputError(f"{what}: {str(text)!r} is not a finite number"
                         + (f" (e.g. {example})" if example else ""))
    return value


def one_line(text: str, limit: int = 400) -> str:
    """``text`` on one line, at most ``limit`` characters (for messages about foreign data)."""
    s = " ".join(str(text).split())
    return s if len(s) <= limit else s[: limit - 1] + "…"


def read_text(path: str | Path, what: str, *, limit: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of ``path`` (a byte-order mark is allowed); InputError otherwise."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > limit:
            raise InputError(f"{path}: {size / 1e6:.0f} MB is too large for a {what} "
                             f"(at most {limit / 1e6:.0f} MB)")
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, not a {what}") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror or e})") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise InputError(f"{path}: not a {what}: byte {e.start} (0x{data[e.start]:02x}) is not "
                         "UTF-8 text") from None


def untrusted(what: str) -> Callable[[Callable[..., T]], Callable[..., T]]:
    """Decorate a reader ``fn(path, ...)``: whatever it raises becomes one InputError.

    A reader checks what it expects and raises InputError subclasses with precise messages;
    this catches the rest (a parser's own exception on bytes nobody foresaw), so that damaged
    input can never surface as a traceback.
    """

    def wrap(fn: Callable[..., T]) -> Callable[..., T]:
        @functools.wraps(fn)
        def inner(path, *args, **kwargs):
            try:
                return fn(path, *args, **kwargs)
            except InputError:
                raise
            except (Exception, RecursionError, MemoryError) as e:  # noqa: BLE001 - the boundary
                raise InputError(f"{path}: not a readable {what} "
                                 f"({type(e).__name__}: {e})") from None
        return inner

    return wrap


class _Failure:
    """An exception raised in a bounded child, carried back by value."""

    def __init__(self, exc: BaseException) -> None:
        self.type = type(exc).__name__
        self.message = str(exc)
        try:
            pickle.dumps(exc)
            self.exc: BaseException | None = exc
        except Exception:  # noqa: BLE001 - an unpicklable exception travels as its text
            self.exc = None


def bounded(fn: Callable[..., T], *args, timeout_s: float, what: str, **kwargs) -> T:
    """``fn(*args, **kwargs)`` in a forked child with a time limit; its result or exception.

    For calls into libraries that can loop or crash on damaged input (HDF5 on a truncated file
    retries its metadata reads for minutes; a corrupt B-tree can crash it). ``what`` names the
    input in the error: "``what``: did not open within N s" or "crashed the reader (signal)".
    The child does only ``fn``; it exits without running the parent's cleanup.
    """
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child
        code = 0
        try:
            os.close(r)
            try:
                payload = pickle.dumps((True, fn(*args, **kwargs)), protocol=5)
            except BaseException as e:  # noqa: BLE001 - everything goes back to the parent
                payload = pickle.dumps((False, _Failure(e)), protocol=5)
            view = memoryview(payload)
            while view:
                view = view[os.write(w, view):]
        except BaseException:  # noqa: BLE001
            code = 1
        finally:
            os._exit(code)
    os.close(w)
    chunks = []
    deadline = time.monotonic() + timeout_s
    try:
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                os.kill(pid, signal.SIGKILL)
                raise InputError(f"{what}: gave no answer within {timeout_s:g} s (a damaged "
                                 "file?); stopped reading it")
            ready, _, _ = select.select([r], [], [], left)
            if not ready:
                continue
            chunk = os.read(r, 1 << 20)
            if not chunk:
                break
            chunks.append(chunk)
    finally:
        os.close(r)
        _reap(pid)
    try:
        ok, value = pickle.loads(b"".join(chunks))
    except Exception:  # noqa: BLE001 - nothing, or half a reply: the child died
        raise InputError(f"{what}: the reader crashed on it (a damaged file?)") from None
    if ok:
        return value
    if value.exc is not None:
        raise value.exc
    raise InputError(f"{what}: {value.type}: {value.message}")


def _reap(pid: int) -> None:
    for _ in range(200):
        try:
            done, _ = os.waitpid(pid, os.WNOHANG)
        except ChildProcessError:
            return
        if done:
            return
        time.sleep(0.005)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
