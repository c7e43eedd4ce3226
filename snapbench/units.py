"""Quantities with units, as read from outside (options, specs, metadata): one reader for
all, so that every value is checked the same way (a finite number, a known unit)."""

from __future__ import annotations

import re

from .errors import InputError, read_number

# factors to the suite's units (kPa, mm)
PRESSURE_UNITS = {"kpa": 1.0, "pa": 1e-3, "mpa": 1e3, "bar": 100.0, "mbar": 0.1,
                  "psi": 6.894757, "hpa": 0.1}
LENGTH_UNITS = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "um": 1e-3, "µm": 1e-3}
ANGLE_UNITS = {"deg": 1.0, "°": 1.0}

_QUANTITY = re.compile(r"\s*([-+0-9.eE]+)\s*([^\s0-9.+-]*)\s*")


def quantity(text: str, what: str, units: dict, default: str, example: str) -> float:
    """A number with an optional unit from ``units`` (factors to the default unit), e.g.
    "1.44mm"; InputError naming ``what`` and giving ``example`` otherwise."""
    m = _QUANTITY.fullmatch(text or "")
    unit = (m.group(2) if m else "").lower() or default
    if not m or unit not in units:
        raise InputError(f"{what} {text!r}: give a value such as {example}")
    return read_number(m.group(1), f"{what} {text!r}", example=example) * units[unit]
