"""The calibrated chart: the model's chart corrected by measured actuators (#27).

Every characterised actuator measures the true p_max/G and p_min/G at its designed geometry.
For each, a discrepancy field delta(theta_s, t_s/r_o) = truth - chart is fitted by a
Gaussian process (scikit-learn's ``GaussianProcessRegressor``): prior mean zero (the chart
is the prior mean of the truth), a Matérn kernel (nu = 5/2) on the chart's normalised axes,
and each measurement's own variance on the diagonal. The hyperparameters (amplitude, one
length scale per axis) maximise the marginal likelihood within :data:`LENGTH_BOUNDS` and
:data:`AMPLITUDE_BOUNDS`: the shortest length scale, a tenth of the domain, bounds how
narrow a feature one measurement can carve (an outlier bends the chart around itself, not
across it), the longest lets a few measurements shift the whole chart; the amplitude runs
from 0.001 G (the model is never taken as exact away from its measurements) to 0.1 G.

A measurement (:func:`measurements`) is what a real bench has, read from the run catalog:
the designed geometry and the metadata of a finished PV run, and the thresholds and initial
slope of its analysis; never the ``simulated`` attribute (the catalog does not hold it).
Its G is the batch's stated G (``G=`` in the metadata), else the median slope-based G of the
batch's actuators (:mod:`..analysis.slope`), else the material's nominal G; its variance
adds the cycles' spread, the casting scatter of G (the batch's slope estimates' robust
spread, else :attr:`.closedloop.Tolerances.g_sigma`) and the mould's geometric scatter
through the chart's slopes (:func:`.closedloop.spread`).

CAL.json (:meth:`Calibration.save`) records the study it was fitted on (its file's SHA-256)
and is refused with another; it holds the fitted hyperparameters and training data (from
which :class:`CalibratedChart` predicts anywhere), the calibrated mean and standard
deviation on the chart's raster, the measurements used and the runs skipped, with why.
Units: p/G dimensionless, G in kPa, theta_s in degrees.
"""

from __future__ import annotations

import hashlib
import json
import math
import warnings
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import InputError, read_text, untrusted
from .chart import Chart

FORMAT = "snapbench-calibration"
VERSION = 1
THRESHOLDS = ("p_max", "p_min")
NU = 2.5  # Matérn smoothness: twice differentiable fields, as the model's are
LENGTH_BOUNDS = (0.1, 3.0)  # length scales, in the chart's normalised axes (domain = 1)
AMPLITUDE_BOUNDS = (1e-6, 1e-2)  # its variance, (p/G)^2: sd 0.001 G (never exact) to 0.1 G
RESTARTS = 4  # optimiser restarts (seeded: a calibration is reproducible)
RASTER = 81  # CAL.json's raster of the chart's domain, n x n
MEAS_FLOOR_KPA = 0.02  # a threshold's least standard error: the extraction's resolution
MIN_BATCH_FOR_SPREAD = 3  # slope estimates a batch needs to give its own casting scatter
POOLED = "pooled"


class CalibrationError(InputError):
    """A calibration that cannot be made or read; the message says why."""


# --- measurements --------------------------------------------------------------------------


@dataclass(frozen=True)
class Measurement:
    """One characterised actuator: p/G at its designed geometry and their variances."""

    path: str
    id: str
    batch: str | None
    material: str
    theta_deg: float
    ts_over_ro: float
    g_kpa: float
    g_source: str  # "stated", "batch slope", "nominal"
    g_rel_sd: float  # the casting's G about g_kpa, relative
    slope_g_kpa: float | None  # the actuator's own slope-based G (a diagnostic)
    p_max_over_g: float
    p_min_over_g: float
    p_max_var: float  # (p/G)^2
    p_min_var: float
    cycles: int

    def y(self, q: str) -> float:
        return getattr(self, f"{q}_over_g")

    def var(self, q: str) -> float:
        return getattr(self, f"{q}_var")


def _num(v) -> float | None:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and \
        math.isfinite(v) else None


def measurements(rows: list[dict], chart: Chart, tol=None) -> tuple[list[Measurement], dict]:
    """The usable measurements among catalog rows (:func:`..records.catalog.select`) and the
    count of the others by why they were left out."""
    from ..analysis.slope import shear_modulus
    from ..records.actuators import MATERIALS, Actuator
    from .closedloop import Tolerances, spread

    tol = tol or Tolerances()
    skipped: dict = {}

    def skip(why):
        skipped[why] = skipped.get(why, 0) + 1

    usable = []
    for r in rows:
        if r.get("protocol") != "pv":
            skip("not a PV run")
            continue
        if r.get("state") != "ok":
            skip(f"{r.get('state') or 'damaged'} run file")
            continue
        try:
            act = Actuator.from_json(json.loads(r.get("actuator") or "{}"))
        except ValueError:
            act = Actuator()
        if not act.known or act.theta_s_deg is None or act.ts_over_ro is None:
            skip("actuator unknown (no --actuator geometry)")
            continue
        if not act.on_chart:
            skip("not the chart's family (r_i/r_o is not 0.2)")
            continue
        th, ts = act.theta_s_deg, act.ts_over_ro
        if not np.isfinite(chart.value("p_max", th, ts)):
            skip("outside the chart's region")
            continue
        pmax, pmin = _num(r.get("p_max_kpa")), _num(r.get("p_min_kpa"))
        if pmax is None or pmin is None:
            skip("no p_max or p_min in its analysis")
            continue
        material = act.material or (f"G={act.G_kpa:g}kPa" if act.G_kpa else None)
        if material is None:
            skip("no material and no G")
            continue
        slope = _num(r.get("slope_kpa_per_ul"))
        s0 = float(chart.value("slope0", th, ts)) if "slope0" in chart.quantities else math.nan
        own = None
        if slope is not None and s0 > 0:
            own = shear_modulus({"kpa_per_ul": slope, "sd_kpa_per_ul": 0.0}, s0, act.r_o_mm)[0]
        usable.append((r, act, material, (th, ts), (pmax, pmin), own))

    # the batch's G: its actuators' slope estimates (a batch-less actuator is its own batch)
    groups: dict = {}
    for r, act, material, _, _, own in usable:
        key = (material, act.batch or f"\0{r['path']}")
        groups.setdefault(key, []).append(own)
    batch_g = {}
    for key, owns in groups.items():
        est = np.array([g for g in owns if g is not None and g > 0])
        med = float(np.median(est)) if est.size else None
        rel = None
        if est.size >= MIN_BATCH_FOR_SPREAD:
            rel = 1.4826 * float(np.median(np.abs(est - med))) / med
        batch_g[key] = (med, rel, est.size)

    out = []
    for r, act, material, (th, ts), (pmax, pmin), own in usable:
        med, rel, n = batch_g[(material, act.batch or f"\0{r['path']}")]
        scatter = rel if rel is not None and rel > 0 else tol.g_sigma
        if act.G_kpa is not None:
            g, src, g_rel = act.G_kpa, "stated", scatter
        elif med is not None:
            # the casting's G about its batch's median: its own scatter and the median's error
            g, src, g_rel = med, "batch slope", scatter * math.sqrt(1 + math.pi / (2 * n))
        elif act.material in MATERIALS:
            g, src, g_rel = MATERIALS[act.material], "nominal", scatter
        else:
            skip("no G (no stated G, slope or known material)")
            continue
        cycles = int(r.get("cycles") or 1)
        geo = {q: float(spread(chart, np.array([th]), np.array([ts]), 1.0, act.r_o_mm,
                               replace(tol, g_sigma=0.0), q)[0]) for q in THRESHOLDS}
        var = {}
        for q, p, sd in (("p_max", pmax, r.get("p_max_std_kpa")),
                         ("p_min", pmin, r.get("p_min_std_kpa"))):
            sd = _num(sd) or 0.0
            meas = (sd ** 2 / cycles + MEAS_FLOOR_KPA ** 2) / g ** 2
            var[q] = meas + (p / g * g_rel) ** 2 + geo[q] ** 2
        out.append(Measurement(str(r["path"]), act.id, act.batch, material, th, ts, float(g),
                               src, float(g_rel), own, pmax / g, pmin / g, var["p_max"],
                               var["p_min"], cycles))
    return out, skipped


# --- the fit -------------------------------------------------------------------------------


def _sklearn():
    """scikit-learn's GP module (the ``calibration`` extra); InputError naming the extra
    where it is not installed."""
    try:
        import sklearn.gaussian_process as gp
        import sklearn.gaussian_process.kernels  # noqa: F401
    except ImportError:
        raise CalibrationError("the calibrated chart needs scikit-learn: pip install "
                               "'snapbench[calibration]'") from None
    return gp


def _kernel(amplitude_sq=1e-6, length=(0.3, 0.3), fixed=False):
    k = _sklearn().kernels
    ConstantKernel, Matern = k.ConstantKernel, k.Matern

    if fixed:
        return ConstantKernel(amplitude_sq, "fixed") * Matern(list(length), "fixed", nu=NU)
    return (ConstantKernel(amplitude_sq, AMPLITUDE_BOUNDS)
            * Matern(list(length), LENGTH_BOUNDS, nu=NU))


def _regressor(X, y, var, kernel, optimise: bool):
    gp = _sklearn().GaussianProcessRegressor(kernel, alpha=np.asarray(var, float), normalize_y=False,
                                  optimizer="fmin_l_bfgs_b" if optimise else None,
                                  n_restarts_optimizer=RESTARTS if optimise else 0,
                                  random_state=0)
    with warnings.catch_warnings():
        # a hyperparameter on its bound is the bound doing its job (documented above)
        warnings.simplefilter("ignore")
        gp.fit(np.asarray(X, float), np.asarray(y, float))
    return gp


@dataclass
class Field:
    """The discrepancy of one threshold: fitted hyperparameters and the training data."""

    amplitude: float  # the discrepancy's prior standard deviation, p/G
    length: tuple  # length scales along (theta_s, t_s/r_o), normalised axes
    u: list  # training inputs, normalised
    v: list
    residual: list  # measured - chart, p/G
    variance: list  # each measurement's own variance, (p/G)^2
    chi2: float  # sum residual^2 / variance: a discrepancy-free chart's statistic
    p_value: float  # chi2's upper tail on len(residual) degrees of freedom

    def predictor(self):
        """The GP with these hyperparameters fixed, conditioned on the training data."""
        X = np.column_stack([self.u, self.v])
        return _regressor(X, self.residual, self.variance,
                          _kernel(self.amplitude ** 2, self.length, fixed=True), False)


def loo_z(f: Field) -> list[float]:
    """Each measurement's leave-one-out standardised residual under the fitted field: how far
    it lies from what the others predict there, in its predictive standard deviations (the
    closed form, Rasmussen & Williams eq. 5.12)."""
    from scipy.linalg import cho_solve

    if len(f.residual) < 2:
        return [0.0] * len(f.residual)
    gp = f.predictor()
    Kinv = cho_solve((gp.L_, True), np.eye(len(f.residual)))
    a = Kinv @ np.asarray(f.residual, float)
    return (a / np.sqrt(np.diag(Kinv))).tolist()


def fit_field(X: np.ndarray, residual: np.ndarray, variance: np.ndarray) -> Field:
    """The discrepancy field's hyperparameters by marginal likelihood (within the bounds)."""
    from scipy.stats import chi2

    X = np.asarray(X, float)
    r = np.asarray(residual, float)
    var = np.asarray(variance, float)
    start = max(float(np.mean(r ** 2)), 10 * AMPLITUDE_BOUNDS[0])
    start = min(start, AMPLITUDE_BOUNDS[1] / 10)
    gp = _regressor(X, r, var, _kernel(start), True)
    k = gp.kernel_
    amp = math.sqrt(float(k.k1.constant_value))
    length = tuple(float(x) for x in np.atleast_1d(k.k2.length_scale))
    if len(length) == 1:
        length = length * 2
    stat = float(np.sum(r ** 2 / var))
    return Field(amp, length, X[:, 0].tolist(), X[:, 1].tolist(), r.tolist(), var.tolist(),
                 stat, float(chi2.sf(stat, r.size)))


def _study_identity(chart: Chart) -> dict:
    path = chart.path
    if not path:
        raise CalibrationError("the chart has no study file to identify")
    digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    return {"file": Path(path).name, "sha256": digest}


@dataclass
class Calibration:
    """Discrepancy fields per material (or one pooled), and what they were fitted on."""

    study: dict
    fields: dict  # material -> {"p_max": Field, "p_min": Field}
    measurements: list  # Measurement
    skipped: dict
    where: str | None = None
    pooled: bool = False

    @property
    def materials(self) -> list[str]:
        return sorted(self.fields)

    def field_for(self, material: str | None) -> tuple[str, dict]:
        """(name, fields) of the material's calibration (the pooled one applies to all)."""
        if self.pooled:
            return POOLED, self.fields[POOLED]
        if material is None and len(self.fields) == 1:
            material = next(iter(self.fields))
        if material not in self.fields:
            raise CalibrationError(
                f"the calibration has no field for material {material!r}: it holds "
                f"{', '.join(self.materials) or 'none'} (calibrate --pool-materials for one "
                "field of all)")
        return material, self.fields[material]

    def chart(self, base: Chart, material: str | None = None) -> "CalibratedChart":
        if _study_identity(base) != self.study:
            raise CalibrationError(
                f"the calibration was fitted on the study {self.study.get('file')} "
                f"(sha256 {str(self.study.get('sha256'))[:12]}...), not on "
                f"{Path(base.path).name}: calibrate again on this study")
        name, fields = self.field_for(material)
        return CalibratedChart(base, fields, name, self)

    # --- the file ----------------------------------------------------------------------
    def to_json(self, base: Chart, raster: int = RASTER) -> dict:
        doc = {"format": FORMAT, "version": VERSION, "study": self.study,
               "where": self.where, "pooled": self.pooled,
               "settings": {"nu": NU, "length_bounds": list(LENGTH_BOUNDS),
                            "amplitude_bounds": list(AMPLITUDE_BOUNDS),
                            "meas_floor_kpa": MEAS_FLOOR_KPA},
               "skipped": self.skipped, "materials": {}}
        for name, fields in sorted(self.fields.items()):
            cal = CalibratedChart(base, fields, name, self)
            T, S, _ = base.field("p_max", raster)
            entry = {"measurements": [asdict(m) for m in self.measurements
                                      if self.pooled or m.material == name]}
            for q in THRESHOLDS:
                mean = cal.value(q, T, S)
                sd = cal.sd(q, T, S)
                entry[q] = {**{k: v for k, v in asdict(fields[q]).items()},
                            "raster": {"theta_deg": T[0].tolist(),
                                       "ts_over_ro": S[:, 0].tolist(),
                                       "mean": _rows(mean), "sd": _rows(sd)}}
            doc["materials"][name] = entry
        return doc

    def save(self, base: Chart, path: str | Path) -> dict:
        doc = self.to_json(base)
        Path(path).write_text(json.dumps(doc, indent=1, allow_nan=False))
        return doc

    @staticmethod
    def load(path: str | Path) -> "Calibration":
        """A CAL.json (:meth:`save`); CalibrationError, one line, for anything else."""
        return _load(path)


@untrusted("calibration")
def _load(path) -> Calibration:
    try:
        doc = json.loads(read_text(Path(path), "calibration (JSON)"))
    except json.JSONDecodeError as e:
        raise CalibrationError(f"{path}: not JSON ({e})") from None
    except InputError as e:
        raise CalibrationError(f"cannot read the calibration {e}") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise CalibrationError(f"{path}: not a snapbench calibration (`design calibrate` "
                               "writes them)")
    if doc.get("version") != VERSION:
        raise CalibrationError(f"{path}: calibration version {doc.get('version')!r}; this "
                               f"snapbench reads {VERSION}: calibrate again")
    study = doc.get("study")
    if not isinstance(study, dict) or not isinstance(study.get("sha256"), str):
        raise CalibrationError(f"{path}: no study identity")
    mats = doc.get("materials")
    if not isinstance(mats, dict) or not mats:
        raise CalibrationError(f"{path}: no calibrated material")
    fields, meas = {}, []
    for name, entry in mats.items():
        try:
            fields[name] = {q: _field(entry[q]) for q in THRESHOLDS}
            meas += [_measurement(m) for m in entry.get("measurements", [])]
        except (KeyError, TypeError, ValueError) as e:
            raise CalibrationError(f"{path}: material {name!r}: a damaged field "
                                   f"({type(e).__name__}: {e})") from None
    return Calibration(study, fields, meas, doc.get("skipped") or {}, doc.get("where"),
                       bool(doc.get("pooled")))


def _measurement(d: dict) -> Measurement:
    m = Measurement(**d)
    for k in ("theta_deg", "ts_over_ro", "g_kpa", "g_rel_sd", "p_max_over_g", "p_min_over_g",
              "p_max_var", "p_min_var"):
        if _num(getattr(m, k)) is None:
            raise ValueError(f"measurement {k} = {getattr(m, k)!r} is not a number")
    return m


def _rows(z: np.ndarray) -> list:
    return [[None if not np.isfinite(x) else round(float(x), 8) for x in row] for row in z]


def _field(d: dict) -> Field:
    f = Field(float(d["amplitude"]), tuple(float(x) for x in d["length"]),
              [float(x) for x in d["u"]], [float(x) for x in d["v"]],
              [float(x) for x in d["residual"]], [float(x) for x in d["variance"]],
              float(d["chi2"]), float(d["p_value"]))
    n = len(f.residual)
    if not (len(f.u) == len(f.v) == len(f.variance) == n and len(f.length) == 2 and n > 0):
        raise ValueError("training arrays of different lengths")
    if not (all(math.isfinite(x) for x in [*f.u, *f.v, *f.residual, f.amplitude, *f.length])
            and all(x > 0 and math.isfinite(x) for x in [*f.variance, *f.length])
            and f.amplitude >= 0):
        raise ValueError("a value that is not a finite number")
    return f


def calibrate(rows: list[dict], chart: Chart, *, pool: bool = False, where: str | None = None,
              tol=None) -> Calibration:
    """Fit the discrepancy fields to the catalog rows' measurements (per material, or one of
    all with ``pool``); CalibrationError where no material has a measurement."""
    meas, skipped = measurements(rows, chart, tol)
    if not meas:
        why = "; ".join(f"{n} {k}" for k, n in sorted(skipped.items())) or "no runs"
        raise CalibrationError(f"no usable PV run to calibrate on ({why})")
    groups: dict = {}
    for m in meas:
        groups.setdefault(POOLED if pool else m.material, []).append(m)
    fields = {}
    for name, ms in sorted(groups.items()):
        u, v = chart.normalise([m.theta_deg for m in ms], [m.ts_over_ro for m in ms])
        X = np.column_stack([u, v])
        fields[name] = {}
        for q in THRESHOLDS:
            base = chart.value(q, [m.theta_deg for m in ms], [m.ts_over_ro for m in ms])
            r = np.array([m.y(q) for m in ms]) - np.asarray(base, float)
            fields[name][q] = fit_field(X, r, [m.var(q) for m in ms])
    return Calibration(_study_identity(chart), fields, meas, skipped, where, pool)


# --- the calibrated chart --------------------------------------------------------------------


@dataclass
class Discrepancy:
    """The calibrated discrepancy's mean and standard deviation anywhere (p/G), from its
    fields alone: small enough to send to the processes of ``design invert --refine``, and
    a callable ``(theta_deg, ts_over_ro) -> (delta p_max/G, delta p_min/G)``."""

    lo: tuple  # the chart's normalisation: (theta_s, t_s/r_o) at the domain's origin
    span: tuple
    fields: dict  # "p_max", "p_min" -> Field

    def __post_init__(self):
        self._gp: dict = {}

    def __getstate__(self):
        return {"lo": self.lo, "span": self.span, "fields": self.fields}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._gp = {}

    def gp(self, name: str):
        if name not in self._gp:
            self._gp[name] = self.fields[name].predictor()
        return self._gp[name]

    def normalised(self, theta_deg, ts_over_ro) -> np.ndarray:
        u = (np.asarray(theta_deg, float) - self.lo[0]) / self.span[0]
        v = (np.asarray(ts_over_ro, float) - self.lo[1]) / self.span[1]
        return np.column_stack(np.broadcast_arrays(np.ravel(u), np.ravel(v)))

    def predict(self, name: str, theta_deg, ts_over_ro, *, with_sd: bool = False):
        shape = np.broadcast(np.asarray(theta_deg), np.asarray(ts_over_ro)).shape
        X = self.normalised(*np.broadcast_arrays(theta_deg, ts_over_ro))
        if with_sd:
            m, s = self.gp(name).predict(X, return_std=True)
            return m.reshape(shape), s.reshape(shape)
        return self.gp(name).predict(X).reshape(shape)

    def __call__(self, theta_deg: float, ts_over_ro: float) -> tuple:
        return tuple(float(self.predict(q, theta_deg, ts_over_ro)) for q in THRESHOLDS)


class CalibratedChart(Chart):
    """A chart whose p_max and p_min (and so p_ratio) are the model's plus the calibrated
    discrepancy's mean; :meth:`sd` their standard deviation. Every other quantity, the
    region and the study points are the base chart's."""

    def __init__(self, base: Chart, fields: dict, material: str, calibration: Calibration):
        self.__dict__.update(base.__dict__)
        self.base = base
        self.material = material
        self.calibration = calibration
        self.fields = fields
        self.discrepancy = Discrepancy(tuple(map(float, base.lo)), tuple(map(float, base.span)),
                                       fields)

    def value(self, name: str, theta_deg, ts_over_ro):
        if name in self.fields:
            base = self.base.value(name, theta_deg, ts_over_ro)
            return base + self.discrepancy.predict(name, theta_deg, ts_over_ro)
        return super().value(name, theta_deg, ts_over_ro)

    def sd(self, name: str, theta_deg, ts_over_ro):
        base = self.base.value(name, theta_deg, ts_over_ro)
        if name not in self.fields:
            return np.where(np.isfinite(base), 0.0, np.nan)
        s = self.discrepancy.predict(name, theta_deg, ts_over_ro, with_sd=True)[1]
        return np.where(np.isfinite(base), s, np.nan)

    @property
    def measured(self) -> list[Measurement]:
        return [m for m in self.calibration.measurements
                if self.calibration.pooled or m.material == self.material]


# --- what to build next ----------------------------------------------------------------------

SUGGEST_RASTER = 41  # candidates and targets: the chart's region on an n x n raster
# with a melody: where a redesign may move each of its actuators (deg, t_s/r_o)
NEIGHBOURHOOD = (5.0, 0.02)
MIN_SEPARATION = 0.02  # normalised: a suggestion stays this far from any measured geometry


# a gain in the design's expected yield (log) below this is one a 1,000-build Monte Carlo
# cannot resolve: about the half-width of its 95 % interval near 97 %
YIELD_RESOLUTION = 0.01


def _posterior_cov(gp, A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """The posterior covariance between normalised points A and B of a fitted GP."""
    from scipy.linalg import solve_triangular

    va = solve_triangular(gp.L_, gp.kernel_(gp.X_train_, A), lower=True)
    vb = solve_triangular(gp.L_, gp.kernel_(gp.X_train_, B), lower=True)
    return gp.kernel_(A, B) - va.T @ vb


@dataclass
class Suggestion:
    theta_deg: float
    ts_over_ro: float
    gain: float  # the fall of the mean sd (p/G) where it is weighed, after the ones before
    before: float  # that mean sd before and after measuring this one
    after: float
    yield_before: float | None = None  # with a melody: its design's expected yield
    yield_after: float | None = None


def neighbourhood(acts, theta_deg, ts_over_ro) -> np.ndarray:
    """Within :data:`NEIGHBOURHOOD` of any of the actuators ``acts`` (each with ``theta_deg``
    and ``ts_over_ro``): where a design of them may move. Boolean, per geometry."""
    th = np.array([a.theta_deg for a in acts])
    ts = np.array([a.ts_over_ro for a in acts])
    x, y = np.asarray(theta_deg, float), np.asarray(ts_over_ro, float)
    if th.size == 0:
        return np.zeros(np.broadcast(x, y).shape, bool)
    return np.any((np.abs(x[..., None] - th) <= NEIGHBOURHOOD[0])
                  & (np.abs(y[..., None] - ts) <= NEIGHBOURHOOD[1]), axis=-1)


def suggest(chart: "CalibratedChart", k: int, *, design=None, n: int = SUGGEST_RASTER,
            ro_mm: float = 10.0, max_p_max_over_g: float | None = None,
            max_dv_over_ro3: float | None = None) -> list[Suggestion]:
    """``k`` geometries, greedily, each with its expected gain given the ones before it (a
    GP's variance does not depend on the values to be measured, so the gains are known
    before anything is moulded).

    Without ``design``: those that most reduce the mean posterior standard deviation of
    p_max/G and p_min/G over the whole region. With one (a dict ``{"acts", "s_max",
    "s_min", "g_kpa", "tol", "gap_kpa", "supply_kpa"}``, a placement on this chart, and
    optionally ``"near"``, the same melody's placement on the model's chart): those that
    most raise the design's expected yield (:class:`.closedloop.YieldEstimate`, whose
    scatter includes the chart's sd at the design's actuators), while the best raises it by
    at least :data:`YIELD_RESOLUTION`; after that, those that most reduce the mean sd over
    the :func:`neighbourhood` of both placements (each weighing half: the truth lies
    between the model and the calibration, and the redesign on the new calibration moves
    between them). Either way only within those neighbourhoods. Each suggestion carries the
    mean sd and, with a design, the expected yield before and after.

    No suggestion lies within :data:`MIN_SEPARATION` of a measured geometry or of another
    suggestion, and each can be measured: its calibrated p_max/G at most
    ``max_p_max_over_g`` (the rig's ceiling over G) and its snap volume dV_max/r_o^3 at most
    ``max_dv_over_ro3`` (the syringe's stroke), where given."""
    from dataclasses import replace as _replace

    from .closedloop import Tolerances, YieldEstimate, spread

    if k < 1:
        return []
    T, S, P = chart.base.field("p_max", n)
    inside = np.isfinite(P) & np.isfinite(chart.base.field("p_min", n)[2])
    cand = np.column_stack([T[inside], S[inside]])
    C = np.column_stack(chart.normalise(cand[:, 0], cand[:, 1]))
    if design is None:
        where = np.ones(len(C), bool)
        weight = np.full(len(C), 1.0 / len(C))
    else:
        # each neighbourhood weighs the same, whatever its size: the calibrated placement's
        # (where the redesign goes first) and the model's (where it may go back to)
        parts = [neighbourhood(a, cand[:, 0], cand[:, 1])
                 for a in (design["acts"], design.get("near", ())) if len(a)]
        where = np.any(parts, axis=0)
        weight = sum(p / p.sum() for p in parts if p.any())[where] / len(parts)
    free = where.copy()
    if max_p_max_over_g is not None:
        free &= np.asarray(chart.value("p_max", cand[:, 0], cand[:, 1])) <= max_p_max_over_g
    if max_dv_over_ro3 is not None:
        free &= np.asarray(chart.base.value("dv", cand[:, 0], cand[:, 1])) <= max_dv_over_ro3
    measured = np.array([chart.normalise(m.theta_deg, m.ts_over_ro) for m in chart.measured],
                        float).reshape(-1, 2)
    if measured.size:
        d = np.hypot(*(C[:, None, :] - measured[None, :, :]).transpose(2, 0, 1))
        free &= d.min(axis=1) >= MIN_SEPARATION
    meas = chart.measured
    g_rel = float(np.median([m.g_rel_sd for m in meas])) if meas else 0.05
    g_med = float(np.median([m.g_kpa for m in meas])) if meas else 701.0
    tol = (design or {}).get("tol") or Tolerances()
    noise = {}  # a new measurement's own variance, as :func:`measurements` would give it
    for q in THRESHOLDS:
        v = np.nan_to_num(chart.value(q, cand[:, 0], cand[:, 1]))
        geo = spread(chart.base, cand[:, 0], cand[:, 1], 1.0, ro_mm,
                     _replace(tol, g_sigma=0.0), q)
        noise[q] = (MEAS_FLOOR_KPA / g_med) ** 2 + (g_rel * v) ** 2 + geo ** 2
    # targets: the weighed raster points, then (with a design) its actuators
    targets = C[where]
    est = None
    if design is not None:
        by = {a.name: a for a in design["acts"]}
        tg = np.array([[by[x].theta_deg, by[x].ts_over_ro] for x in design["s_max"]])
        targets = np.vstack([targets, np.column_stack(chart.normalise(tg[:, 0], tg[:, 1]))])
        est = YieldEstimate(chart, design["acts"], design["s_max"], design["s_min"],
                            design["g_kpa"], ro_mm, tol, gap_kpa=design["gap_kpa"],
                            supply_kpa=design["supply_kpa"])
    nw = int(where.sum())
    cov_tc, cov_cc, var_t = {}, {}, {}
    for q in THRESHOLDS:
        gp = chart.discrepancy.gp(q)
        cov_tc[q] = _posterior_cov(gp, targets, C)
        cov_cc[q] = _posterior_cov(gp, C, C)
        var_t[q] = np.maximum(np.diag(_posterior_cov(gp, targets, targets)), 0.0)

    def mean_sd(var):
        return float(np.mean([weight @ np.sqrt(var[q][:nw]) for q in THRESHOLDS]))

    def yield_now(var):
        if est is None:
            return None
        return math.exp(est({q: np.sqrt(var[q][nw:]) for q in THRESHOLDS}))

    out = []
    for _ in range(k):
        if not free.any():
            break
        # the mean sd each candidate would leave: its variance reduction at every target is
        # cov^2 / (var + noise)
        left, at = [], {}
        for q in THRESHOLDS:
            s_all = np.maximum(np.diag(cov_cc[q]), 0.0) + noise[q]
            red = cov_tc[q] ** 2 / s_all
            left.append(weight @ np.sqrt(np.maximum(var_t[q][:nw, None] - red[:nw], 0.0)))
            at[q] = np.sqrt(np.maximum(var_t[q][nw:, None] - red[nw:], 0.0))
        left = np.mean(left, axis=0)
        j = int(np.argmax(np.where(free, -left, -np.inf)))
        if est is not None:
            # the design's expected yield once the candidate is measured (the sd it leaves
            # at the design's actuators): the one that raises it most, while that gain is
            # one the yield can resolve
            idx = np.flatnonzero(free)
            logy = np.array([est({q: at[q][:, i] for q in THRESHOLDS}) for i in idx])
            if logy.max() - est({q: np.sqrt(var_t[q][nw:]) for q in THRESHOLDS}) \
                    >= YIELD_RESOLUTION:
                j = int(idx[np.argmax(logy)])
        before, y0 = mean_sd(var_t), yield_now(var_t)
        for q in THRESHOLDS:
            s = max(float(cov_cc[q][j, j]), 0.0) + float(noise[q][j])
            var_t[q] = np.maximum(var_t[q] - cov_tc[q][:, j] ** 2 / s, 0.0)
            cov_tc[q] = cov_tc[q] - np.outer(cov_tc[q][:, j], cov_cc[q][j]) / s
            cov_cc[q] = cov_cc[q] - np.outer(cov_cc[q][:, j], cov_cc[q][j]) / s
        after = mean_sd(var_t)
        free &= np.hypot(*(C - C[j]).T) >= MIN_SEPARATION
        out.append(Suggestion(float(cand[j, 0]), float(cand[j, 1]), before - after, before,
                              after, y0, yield_now(var_t)))
    return out
