"""Readers for PV records: run files, CSV with units in the header, simulation JSON.

Everything comes out in kPa, µL and s: ``{"volume_ul", "p_kpa", "t_s"?, ...}``.
"""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np

from ..errors import InputError, read_text, untrusted
from ..units import PRESSURE_UNITS


class ImportError_(InputError):
    """A file that cannot be read as a PV record (bad columns, units, values)."""


VOLUME_UNITS = {"ul": 1.0, "µl": 1.0, "mm3": 1.0, "ml": 1000.0, "cm3": 1000.0, "l": 1e6, "m3": 1e9,
                "nl": 1e-3}
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "min": 60.0, "h": 3600.0}
# what the paper's rig can record: the transducer's span (15.2 Pa per count of a 16-bit ±10 V
# card, about ±498 kPa) and the 50 mL syringe; a CSV value beyond them is a wrong unit or junk
RIG_MAX_KPA = 500.0
RIG_MAX_UL = 50_000.0


def _column(name: str) -> tuple[str | None, str | None]:
    """(quantity, unit) from a header such as 'Volume [mL]' or 'pressure_kpa'."""
    n = name.strip().lower()
    m = re.match(r"^(.*?)\s*[\[(]\s*([^\])]+)\s*[\])]\s*$", n)
    if m:
        base, unit = m.group(1).strip(), m.group(2).strip().replace(" ", "")
    else:
        parts = re.split(r"[_\s]+", n)
        base, unit = parts[0], (parts[-1] if len(parts) > 1 else None)
    if base.startswith("vol") or base in ("v", "cvol"):
        q = "volume"
    elif base.startswith("press") or base in ("p", "pcav"):
        q = "pressure"
    elif base.startswith("time") or base == "t":
        q = "time"
    else:
        q = None
    return q, unit


@untrusted("CSV file")
def read_csv(path: str | Path) -> dict:
    """A PV record from a CSV with units in its header (kPa, µL, s out)."""
    path = Path(path)
    text = read_text(path, "CSV file")
    if "\x00" in text:
        raise ImportError_(f"{path}: not a CSV file (it contains NUL bytes)")
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines:
        raise ImportError_(f"{path}: the file is empty")
    header = lines[0].lstrip("#").strip()
    cols = next(csv.reader([header]))
    found: dict[str, tuple[int, float]] = {}
    for i, c in enumerate(cols):
        q, unit = _column(c)
        if q is None:
            continue
        table = {"volume": VOLUME_UNITS, "pressure": PRESSURE_UNITS, "time": TIME_UNITS}[q]
        if unit is None:
            raise ImportError_(f"{path}: column {c!r} has no unit; write e.g. "
                               f"'{q} [{next(iter(table))}]' or '{q}_{next(iter(table))}'")
        if unit not in table:
            raise ImportError_(f"{path}: column {c!r}: unknown unit {unit!r}; known: "
                               f"{', '.join(table)}")
        found[q] = (i, table[unit])
    for q in ("volume", "pressure"):
        if q not in found:
            raise ImportError_(f"{path}: no {q} column in the header {header!r}; expected e.g. "
                               "'# Volume [mL],Pressure [Bar]' or 'volume_ul,pressure_kpa,time_s'")
    rows = list(csv.reader(lines[1:]))
    if not rows:
        raise ImportError_(f"{path}: header only, no data rows")
    out = {}
    for q, (i, scale) in found.items():
        vals = []
        for r in rows:
            try:
                vals.append(float(r[i]) if i < len(r) and r[i].strip() else np.nan)
            except ValueError:
                vals.append(np.nan)
        out[q] = np.asarray(vals) * scale
    ok = np.isfinite(out["volume"]) & np.isfinite(out["pressure"])
    if "time" in out:
        ok &= np.isfinite(out["time"])
    if ok.sum() < 5:
        raise ImportError_(f"{path}: only {int(ok.sum())} rows with numeric volume and pressure")
    line_no = np.flatnonzero(ok) + 2  # the file's line of each kept row (after the header)
    for q, limit, what in (("pressure", RIG_MAX_KPA, "kPa, beyond the transducer's span "
                            f"(±{RIG_MAX_KPA:g} kPa)"),
                           ("volume", RIG_MAX_UL, f"µL, beyond the {RIG_MAX_UL / 1000:g} mL "
                            "syringe")):
        bad = np.flatnonzero(np.abs(out[q][ok]) > limit)
        if bad.size:
            raise ImportError_(f"{path}: line {line_no[bad[0]]}: {q} {out[q][ok][bad[0]]:.6g} "
                               f"{what}: not a record of this rig; check the column's unit")
    if "time" in out:
        t = out["time"][ok]
        back = np.flatnonzero(np.diff(t) <= 0)
        if back.size:
            raise ImportError_(f"{path}: line {line_no[back[0] + 1]}: time {t[back[0] + 1]:.6g} s "
                               f"does not follow {t[back[0]]:.6g} s: the time column must increase")
    rec = {"volume_ul": out["volume"][ok], "p_kpa": out["pressure"][ok]}
    if "time" in out:
        rec["t_s"] = out["time"][ok]
    dropped = int(ok.size - ok.sum())
    if dropped:
        first = int(np.flatnonzero(~ok)[0]) + 2
        rec["note"] = (f"{path}: {dropped} of {ok.size} rows dropped (an empty, text, NaN or "
                       f"infinite cell; the first on line {first})")
    rec["dropped_rows"] = dropped
    return rec


@untrusted("simulation JSON file")
def read_simulation_json(path: str | Path) -> dict:
    """The shape the authors' Abaqus scripts write: ``{"params", "p": {"infl", "defl"},
    "v": {...}, "t": {...}}`` with optional ``"d"``/``"U2"``, ``"ALLIE"``, ``"ALLVD"``.

    Units: ``params.units`` may give ``{"p": "MPa", "v": "mm3"}``; the default is kPa and µL.
    """
    path = Path(path)
    try:
        d = json.loads(read_text(path, "simulation JSON file"))
    except json.JSONDecodeError as e:
        raise ImportError_(f"{path}: not valid JSON ({e})") from None
    if not isinstance(d, dict) or "p" not in d or "v" not in d:
        raise ImportError_(f"{path}: expected keys 'p' and 'v' with 'infl' and 'defl' lists")
    params = d.get("params") or {}
    if not isinstance(params, dict) or not isinstance(params.get("units", {}), dict):
        raise ImportError_(f"{path}: 'params' must be an object, with 'units' an object such as "
                           '{"p": "kPa", "v": "uL"}')
    units = params.get("units", {})
    ps = PRESSURE_UNITS.get(str(units.get("p", "kpa")).lower())
    vs = VOLUME_UNITS.get(str(units.get("v", "ul")).lower())
    if ps is None or vs is None:
        raise ImportError_(f"{path}: unknown units {units}")
    out = {}
    for key, name, scale in (("p", "p_kpa", ps), ("v", "volume_ul", vs), ("t", "t_s", 1.0),
                             ("d", "y", 1.0), ("U2", "y", 1.0), ("ALLIE", "allie", 1.0),
                             ("ALLVD", "allvd", 1.0)):
        if key not in d:
            continue
        part = d[key]
        if not isinstance(part, dict) or "infl" not in part or "defl" not in part:
            raise ImportError_(f"{path}: '{key}' needs 'infl' and 'defl' lists")
        try:
            arr = np.concatenate([np.asarray(part["infl"], float).ravel(),
                                  np.asarray(part["defl"], float).ravel()])
        except (TypeError, ValueError):
            raise ImportError_(f"{path}: '{key}' must hold lists of numbers") from None
        out[name] = arr * scale
    for name, arr in out.items():
        if arr.size != out["volume_ul"].size:
            raise ImportError_(f"{path}: every series needs one value per point of 'v' "
                               f"({name}: {arr.size}, v: {out['volume_ul'].size})")
    if out["p_kpa"].size < 5:
        raise ImportError_(f"{path}: 'p' and 'v' must have the same (>= 5) number of points")
    out["params"] = params
    return out


def load_record(path: str | Path, *, salvage: bool = False) -> dict:
    """Any supported file -> record in kPa / µL / s.

    A damaged run file (seals that do not verify, rows that are not data) is refused unless
    ``salvage``: then what can be trusted is returned, with a ``note`` saying what was not."""
    path = Path(path)
    if not path.exists():
        raise ImportError_(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix in (".h5", ".hdf5"):
        from ..records.runfile import read

        return record_of_run(read(path), path, salvage=salvage)
    if suffix == ".csv" or suffix == ".txt":
        return read_csv(path)
    if suffix == ".json":
        return read_simulation_json(path)
    raise ImportError_(f"{path}: unknown file type {suffix!r}; use .h5, .csv or .json")


def record_of_run(run, path, *, salvage: bool = False) -> dict:
    """The measurement of a run file already read (:class:`records.runfile.Run`) as a
    record, with the same damage rule as :func:`load_record`."""
    m = run.measurement()
    if run.damage and not salvage:
        raise ImportError_(f"{path}: damaged ({run.damage}); --salvage analyses the part "
                           "that can be trusted")
    if m["t_s"].size < 5:
        raise ImportError_(f"{path}: only {m['t_s'].size} measurement steps in the run")
    rec = {"volume_ul": m["volume_ul"], "p_kpa": m["p_kpa"], "t_s": m["t_s"]}
    if run.damage:
        rec["note"] = f"{path} is damaged: {run.damage}; analysed what can be trusted"
    return rec


def import_record(path: str | Path, rec: dict, *, source: str) -> Path:
    """Write an imported record (kPa, µL, s) as a complete run file, strokes numbered by the
    direction the volume runs."""
    from ..records.runfile import RunWriter
    from .thresholds import clean, split_strokes

    v, p, t = clean(rec["volume_ul"], rec["p_kpa"], rec.get("t_s"))
    if t is None:
        t = np.arange(v.size, dtype=float)
    stroke = np.zeros(v.size, int)
    direction = np.zeros(v.size, int)
    for i, s in enumerate(split_strokes(v, p, min_points=2)):
        sl = slice(s.start, s.start + s.volume_ul.size)
        stroke[sl] = i
        direction[sl] = 1 if s.direction == "loading" else -1
    w = RunWriter(path, protocol="import", parameters={"source": source}, rig={},
                  notes=f"imported from {source}", extra_attrs={"params": json.dumps(
                      rec.get("params", {}), default=str)})
    w.append({"t_s": t, "volume_ul": v, "p_kpa": p, "p_std_kpa": np.zeros(v.size),
              "count": np.ones(v.size, int), "cycle": stroke // 2, "stroke": stroke,
              "direction": direction, "phase": np.zeros(v.size, int)})
    w.seal(float(t[-1]) if t.size else 0.0, {"phase": "imported"})
    w.close("complete")
    return Path(path)
