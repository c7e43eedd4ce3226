"""The actuator a run was made on, as the bench knows it: the run file's ``actuator`` attribute
(docs/run-format.md). Read from ``--actuator "id=D5-3 theta=46.3 ts=1.44mm ro=10mm
material=pdms batch=B2"``, from a run file, or from the catalog.

What is known is what was designed and recorded at the bench: the geometry as drawn, the
material (by the names the suite knows) or the batch's stated shear modulus (``G=701kPa``),
the casting batch, free tags. A simulated actuator's truth is never here (the run file's
``simulated`` attribute holds it, on the simulated rig only).
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, field

from ..errors import InputError
from ..units import ANGLE_UNITS, LENGTH_UNITS, PRESSURE_UNITS, quantity

MATERIALS = {"pdms": 701.0, "dragon-skin-30": 262.0}  # nominal initial shear modulus G, kPa
RI_OVER_RO = 0.2  # the chart's cavity radius ratio: r_i = 2 mm at r_o = 10 mm
UNKNOWN = "unknown"
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.:/+#-]{0,63}")
_KEYS = ("id", "theta", "ts", "ro", "ri", "material", "G", "batch")


class MetadataError(InputError):
    pass


@dataclass(frozen=True)
class Actuator:
    """One actuator under test. Lengths in mm, theta in degrees, G in kPa; None: not known."""

    id: str = UNKNOWN
    theta_s_deg: float | None = None
    t_s_mm: float | None = None
    r_o_mm: float | None = None
    r_i_mm: float | None = None
    material: str | None = None
    G_kpa: float | None = None  # the batch's stated G (``G=...``), not the material's nominal
    batch: str | None = None
    tags: dict = field(default_factory=dict)

    @property
    def known(self) -> bool:
        return self.id != UNKNOWN or any(v is not None for k, v in asdict(self).items()
                                         if k not in ("id", "tags"))

    @property
    def ts_over_ro(self) -> float | None:
        if self.t_s_mm is None or self.r_o_mm is None:
            return None
        return self.t_s_mm / self.r_o_mm

    @property
    def on_chart(self) -> bool:
        """The chart's family: a geometry given, and r_i/r_o = 0.2 (the only ratio it holds)."""
        return (self.theta_s_deg is not None and self.ts_over_ro is not None
                and self.r_i_mm is not None
                and abs(self.r_i_mm / self.r_o_mm - RI_OVER_RO) < 1e-6)

    def nominal_g_kpa(self) -> float | None:
        """The stated G, else the material's nominal one, else None."""
        if self.G_kpa is not None:
            return self.G_kpa
        return MATERIALS.get(self.material) if self.material else None

    def to_json(self) -> dict:
        """The run file's ``actuator`` attribute: every field, ``null`` where not known."""
        return asdict(self)

    @classmethod
    def from_json(cls, d) -> "Actuator":
        """From a run file's ``actuator`` attribute (an older file's extra keys, such as a load
        test's ``apex``, are left out; a foreign value makes that field unknown)."""
        if not isinstance(d, dict):
            return cls()
        kw = {}
        for k in ("theta_s_deg", "t_s_mm", "r_o_mm", "r_i_mm", "G_kpa"):
            v = d.get(k)
            kw[k] = (float(v) if isinstance(v, (int, float)) and not isinstance(v, bool)
                     and math.isfinite(v) else None)
        for k in ("id", "material", "batch"):
            v = d.get(k)
            kw[k] = v if isinstance(v, str) and v else None
        kw["id"] = kw["id"] or UNKNOWN
        kw["tags"] = {str(k): str(v) for k, v in d.get("tags", {}).items()} if isinstance(
            d.get("tags"), dict) else {}
        return cls(**kw)

    def describe(self) -> str:
        """One line for people: ``D5-3: 46.3°, t_s 1.44 mm, r_o 10 mm, pdms, batch B2``."""
        if not self.known:
            return "unknown (no --actuator given)"
        parts = []
        if self.theta_s_deg is not None:
            parts.append(f"{self.theta_s_deg:g}°")
        if self.t_s_mm is not None:
            parts.append(f"t_s {self.t_s_mm:g} mm")
        if self.r_o_mm is not None:
            parts.append(f"r_o {self.r_o_mm:g} mm")
        if self.r_i_mm is not None and not self.on_chart:
            parts.append(f"r_i {self.r_i_mm:g} mm")
        if self.material:
            parts.append(self.material)
        if self.G_kpa is not None:
            parts.append(f"G {self.G_kpa:g} kPa (stated)")
        if self.batch:
            parts.append(f"batch {self.batch}")
        parts += [f"{k}={v}" for k, v in self.tags.items()]
        return f"{self.id}: " + ", ".join(parts) if parts else self.id


def described(attr: str) -> str:
    """:meth:`Actuator.describe` of a run file's ``actuator`` attribute (JSON text); a
    performance's per-note records by their ids."""
    import json

    try:
        meta = json.loads(attr or "{}")
    except ValueError:
        meta = {}
    if isinstance(meta, dict) and isinstance(meta.get("notes"), dict) and meta["notes"]:
        return "piano: " + ", ".join(f"{n} {Actuator.from_json(v).id}"
                                     for n, v in meta["notes"].items())
    return Actuator.from_json(meta).describe()


def parse(text: str, what: str = "--actuator") -> Actuator:
    """``"id=D5-3 theta=46.3 ts=1.44mm ro=10mm material=pdms batch=B2"`` -> Actuator.

    Keys: ``id``, ``batch`` (names), ``theta`` (degrees), ``ts``, ``ro``, ``ri`` (lengths,
    mm by default; r_i defaults to 0.2 r_o, the chart's), ``material`` (pdms or
    dragon-skin-30), ``G`` (the batch's stated shear modulus, kPa by default); any other
    ``key=value`` is a free tag. MetadataError, one line, for anything else."""
    try:
        return _parse(text, what)
    except MetadataError:
        raise
    except InputError as e:  # a quantity's own message: already one line naming the item
        raise MetadataError(str(e)) from None


def _parse(text: str, what: str) -> Actuator:
    kw: dict = {}
    tags: dict = {}
    seen: set = set()
    tokens = (text or "").replace(",", " ").split()
    if not tokens:
        raise MetadataError(f"{what} is empty: give e.g. \"id=D5-3 theta=46.3 ts=1.44mm "
                            "ro=10mm material=pdms batch=B2\"")
    for tok in tokens:
        key, eq, val = tok.partition("=")
        if not eq or not key or not val:
            raise MetadataError(f"{what} item {tok!r}: expected key=value (keys "
                                f"{', '.join(_KEYS)}, or a tag of your own)")
        k = key if key == "G" else key.lower()
        if k in seen:
            raise MetadataError(f"{what}: {key} given twice")
        seen.add(k)
        if k in ("id", "batch") or k not in _KEYS:
            if not _NAME.fullmatch(val):
                raise MetadataError(f"{what} item {tok!r}: a name of letters, digits and "
                                    "_.:/+#- (at most 64)")
            if k in ("id", "batch"):
                kw[k] = val
            else:
                if not _NAME.fullmatch(key):
                    raise MetadataError(f"{what} item {tok!r}: a tag's key is a name")
                tags[key] = val
        elif k == "theta":
            v = quantity(val, f"{what} theta", ANGLE_UNITS, "deg", "theta=46.3")
            if not 0 < v < 90:
                raise MetadataError(f"{what} theta={val}: the cone angle is between 0 and 90°")
            kw["theta_s_deg"] = v
        elif k in ("ts", "ro", "ri"):
            v = quantity(val, f"{what} {k}", LENGTH_UNITS, "mm", f"{k}=1.44mm")
            if not (v > 0 or (k == "ri" and v == 0)) or v > 1000:
                raise MetadataError(f"{what} {k}={val}: a length above 0 and up to 1 m")
            kw[{"ts": "t_s_mm", "ro": "r_o_mm", "ri": "r_i_mm"}[k]] = v
        elif k == "material":
            m = val.lower()
            if m not in MATERIALS:
                raise MetadataError(f"{what} material={val}: one of {', '.join(MATERIALS)} "
                                    "(or give the batch's G=...kPa)")
            kw["material"] = m
        elif k == "G":
            v = quantity(val, f"{what} G", PRESSURE_UNITS, "kpa", "G=701kPa")
            if not 0 < v < 1e7:
                raise MetadataError(f"{what} G={val}: a shear modulus above 0")
            kw["G_kpa"] = v
    ro, ts, ri = kw.get("r_o_mm"), kw.get("t_s_mm"), kw.get("r_i_mm")
    if ro is not None and ri is None:
        kw["r_i_mm"] = RI_OVER_RO * ro
    if ro is not None and ts is not None and not ts < ro:
        raise MetadataError(f"{what}: the shell's thickness ts ({ts:g} mm) must be below its "
                            f"radius ro ({ro:g} mm)")
    if ro is not None and kw.get("r_i_mm") is not None and not kw["r_i_mm"] < ro:
        raise MetadataError(f"{what}: ri ({kw['r_i_mm']:g} mm) must be below ro ({ro:g} mm)")
    return Actuator(**kw, tags=tags)
