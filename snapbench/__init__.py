"""snapbench: design, characterise and play soft inflatable conical-shell actuators.

The library's public names (docs/python.md) are imported on first use, so that ``import
snapbench`` costs neither Qt (the live window) nor numba (the analysis kernel) nor the
shell model: ``snapbench.Bench``, ``read_run``, ``analyze``, ``plot``, ``list_protocols``,
``chart``, ``query``, ``design_sequence``, ``design_actuators``, ``play``, ``RunHandle``,
``RunResult``, the closed loop ``ClosedLoop`` (and its ``Stopped``), and the errors
``InputError``, ``InstrumentError``, ``RunFileError``."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

_API = ("Bench", "RunHandle", "RunResult", "read_run", "analyze", "plot", "list_protocols",
        "chart", "query", "design_sequence", "design_actuators", "play", "InputError",
        "InstrumentError", "RunFileError", "ClosedLoop", "Stopped")

__all__ = ["__version__", *_API]

if TYPE_CHECKING:  # what a type checker and an editor see; at run time __getattr__
    from .api import (Bench, InputError, InstrumentError, RunFileError, RunHandle,
                      RunResult, analyze, chart, design_actuators, design_sequence,
                      list_protocols, play, plot, query, read_run)
    from .loop import ClosedLoop, Stopped


def __getattr__(name: str) -> Any:
    if name in ("ClosedLoop", "Stopped"):
        from . import loop

        return getattr(loop, name)
    if name in _API:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'snapbench' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_API])
