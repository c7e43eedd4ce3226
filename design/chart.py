"""Selection chart (S6.1) and inverse design (S6.2, S6.3) over a parameter-study dataset.

Construction, as S6.1 describes it: the achievable region is bounded by the zero contour of
p_max - p_min, extrapolated over the grid points without hysteresis and found by marching
squares; inside it a triangular mesh (edges at most 4 % of the domain) carries the study's
values smoothed by a Gaussian filter (sigma 5 % of the domain, 7 % for the isochoric
quantities, which scatter more), and a cubic interpolation on that mesh gives every quantity
anywhere in the region. All lengths in the (theta_s, t_s/r_o) plane are measured in the
domain's normalised coordinates (each axis scaled to [0, 1]).

Inverse design intersects the contours of two quantities numerically and reports every
intersection (Fig. S20 has two).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import InputError, read_text, untrusted

DATA = Path(__file__).parent / "data"

# chart quantity -> (dataset key, None for a ratio in DERIVED; label; isochoric?)
QUANTITIES = {
    "p_max": ("p_max_over_g", r"$p_{max}/G$", False),
    "p_min": ("p_min_over_g", r"$p_{min}/G$", False),
    "dv": ("v_max_over_ro3", r"$\Delta V_{max}/r_o^3$ (isochoric, inflation)", True),
    "dv_min": ("v_min_over_ro3", r"$\Delta V_{min}/r_o^3$ (isochoric, deflation)", True),
    "v_pmax": ("v_pmax_over_ro3", r"$V|_{p_{max}}/r_o^3$ (volume at $p_{max}$)", False),
    "v_pmin": ("v_pmin_over_ro3", r"$V|_{p_{min}}/r_o^3$ (volume at $p_{min}$)", False),
    "dy": ("dy_states_over_ro", r"$(y|_{p_{min}} - y|_{p_{max}})/r_o$", False),
    "du": ("du_pmin_over_g_ro3", r"$\Delta U_{min}/(G r_o^3)$", False),
    "p_ratio": (None, r"$p_{min}/p_{max}$", False),
    "dv_ratio": (None, r"$\Delta V_{min}/\Delta V_{max}$", True),
    "dpdf": ("dpdf_pmax_ro2", r"$r_o^2\,dp_{max}/dF_y$", False),
    # below 1 where the cone buckles out of axisymmetry before its axisymmetric p_max: the
    # chart's p_max there is an upper bound (docs/shell-model.md, 3D stability)
    "buckle": ("p_buckle_over_pmax", r"$p$ at first 3D instability $/\,p_{max}$", False),
    # 1 where the state at p_min has its cavity surface pushed through itself by a fold (the
    # model has no self-contact), so p_min there is not a real shell's; smoothed, a share
    "fold": ("p_min_folded", r"$p_{min}$ state folded through itself", False),
    # the PV curve's initial slope r_o^3/G dp/dV at V = 0 (the model's stress-free tangent):
    # G of a casting from its measured initial slope (the paper's Fig. 2A fit)
    "slope0": ("dpdv0_ro3_over_g", r"$r_o^3/G\,dp/dV|_{V=0}$", False),
}


# ratios are taken of the smoothed fields (not smoothed themselves), so that a design read off
# a ratio contour has exactly the ratio of the two fields it is built from
DERIVED = {"p_ratio": ("p_min", "p_max"), "dv_ratio": ("dv_min", "dv")}


BUCKLE_WARN = 0.98  # below this share of p_max, invert warns that 3D p_max may be lower
FOLD_WARN = 0.5  # from this (smoothed) share of folded p_min states, invert warns about p_min


class ChartError(InputError):
    """A query or target the chart cannot answer; the message says what can be reached."""


DEFAULT_STUDY = "study-mesh4.json"  # the one docs, tests and benchmarks are computed from


def default_dataset() -> Path:
    """The shipped study the chart reads by default (design/data/); others beside it are
    read with ``--study``."""
    path = DATA / DEFAULT_STUDY
    if not path.exists():
        raise ChartError(f"no study dataset {path}: run `snapbench design study --mesh 4`")
    return path


_VALUE_KEYS = ("_over_g", "_over_ro3", "_over_ro", "_ro2", "_over_pmax", "_folded")  # checked


@untrusted("study dataset")
def _read_study(path: Path) -> dict:
    """A study dataset's JSON, with every point's coordinates and values checked."""
    try:
        data = json.loads(read_text(path, "study dataset (JSON)"))
    except json.JSONDecodeError as e:
        raise ChartError(f"cannot read the study {path}: {e}") from None
    except InputError as e:
        raise ChartError(f"cannot read the study {e}") from None
    points = data.get("points") if isinstance(data, dict) else None
    if not isinstance(points, list) or not all(isinstance(p, dict) for p in points):
        raise ChartError(f"{path}: not a study dataset (no list of 'points'; `snapbench design "
                         "study` writes them)")
    for p in points:
        if p.get("status") != "ok":
            continue  # a point that failed says why, and the chart leaves it out
        for key in ("theta_deg", "ts_over_ro"):
            v = p.get(key)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                raise ChartError(f"{path}: a point without a finite {key!r}")
        for key, v in p.items():
            if key.endswith(_VALUE_KEYS) and v is not None and (
                    not isinstance(v, (int, float)) or not math.isfinite(v)):
                raise ChartError(f"{path}: point ({p['theta_deg']}, {p['ts_over_ro']}): "
                                 f"{key} = {v!r} is not a number")
    if not isinstance(data.get("provenance", {}), dict):
        raise ChartError(f"{path}: 'provenance' must be an object")
    return data


@dataclass
class Design:
    theta_deg: float
    ts_over_ro: float
    ts_mm: float
    values: dict  # every chart quantity at the design
    sensitivity: dict  # d p/dtheta (per degree) and d p/d(t_s/r_o), for p_max and p_min, over G
    ro_mm: float = 10.0
    g_kpa: float | None = None  # the material's G, where the design fixes it (S6.3)


class Chart:
    """Smoothed, interpolated study over its achievable region."""

    def __init__(self, points: list[dict], *, edge: float = 0.04, sigma: float = 0.05,
                 sigma_isochoric: float = 0.07):
        import matplotlib.tri as mtri
        from contourpy import contour_generator
        from scipy.interpolate import RegularGridInterpolator

        ok = [p for p in points if p.get("status") == "ok"]
        if len(ok) < 6:
            raise ChartError(f"the study has {len(ok)} usable points: too few for a chart")
        self.points = ok
        self.provenance: dict = {}
        self.path: str | None = None
        th = np.array(sorted({p["theta_deg"] for p in ok}))
        ts = np.array(sorted({p["ts_over_ro"] for p in ok}))
        self.theta_axis, self.ts_axis = th, ts
        self.lo = np.array([th[0], ts[0]])
        self.span = np.array([th[-1] - th[0], ts[-1] - ts[0]])
        xy = np.array([[p["theta_deg"], p["ts_over_ro"]] for p in ok])
        self.xy = (xy - self.lo) / self.span
        # the region: zero contour of p_max - p_min on the grid; points without hysteresis
        # (no snap found) are given the negative of the smallest hysteresis seen, so the
        # zero contour falls between them and their neighbours (the extrapolation)
        d = np.full((ts.size, th.size), np.nan)
        known = np.zeros(d.shape, bool)  # simulated, with hysteresis or with none
        flat = np.zeros(d.shape, bool)
        for p in ok:
            i = np.searchsorted(ts, p["ts_over_ro"])
            j = np.searchsorted(th, p["theta_deg"])
            a, b = p.get("p_max_over_g"), p.get("p_min_over_g")
            if a is not None and b is not None:
                d[i, j] = a - b
                known[i, j] = True
            elif a is None:  # no pressure maximum: no snap, no hysteresis
                flat[i, j] = known[i, j] = True
        pos = d[np.isfinite(d) & (d > 0)]
        if pos.size == 0:
            raise ChartError("no point of the study has hysteresis (p_max > p_min)")
        d[flat] = -pos.min()
        # grid points that failed, are missing, or lack a p_min take their nearest known
        # neighbour's value: they say nothing about the boundary
        if (~known).any():
            from scipy.interpolate import NearestNDInterpolator

            ii, jj = np.nonzero(known)
            near = NearestNDInterpolator(np.column_stack([ii, jj]), d[known])
            mi, mj = np.nonzero(~known)
            d[mi, mj] = near(np.column_stack([mi, mj]))
        gx, gy = self.normalise(th, ts)
        self._hyst = RegularGridInterpolator((gy, gx), d, bounds_error=False, fill_value=None)
        lines = contour_generator(gx, gy, d).lines(0.0)
        self.boundary = [np.asarray(ln) for ln in lines]
        # triangular mesh of the region, edges <= `edge` (equilateral-ish lattice)
        h = edge
        rows = []
        for k, y in enumerate(np.arange(0.0, 1.0 + 1e-9, h * math.sqrt(3) / 2)):
            x = np.arange(0.0 if k % 2 == 0 else h / 2, 1.0 + 1e-9, h)
            rows.append(np.column_stack([x, np.full(x.size, y)]))
        edge_pts = np.linspace(0.0, 1.0, int(round(1 / h)) + 1)
        border = np.vstack([np.column_stack([edge_pts, np.zeros_like(edge_pts)]),
                            np.column_stack([edge_pts, np.ones_like(edge_pts)]),
                            np.column_stack([np.zeros_like(edge_pts), edge_pts]),
                            np.column_stack([np.ones_like(edge_pts), edge_pts])])
        nodes = np.unique(np.round(np.vstack(rows + [border, self.xy]), 9), axis=0)
        inside = self._hysteretic(nodes) > 0
        nodes = nodes[inside]
        tri = mtri.Triangulation(nodes[:, 0], nodes[:, 1])
        a, b, c = (nodes[tri.triangles[:, k]] for k in range(3))
        longest = np.max([np.hypot(*(a - b).T), np.hypot(*(b - c).T), np.hypot(*(c - a).T)],
                         axis=0)
        centre = (a + b + c) / 3
        tri.set_mask((longest > 1.5 * h) | (self._hysteretic(centre) <= 0))
        self.tri = tri
        self.nodes = nodes
        self._interp = {}
        for name, (key, _, iso) in QUANTITIES.items():
            if name in DERIVED:
                continue
            vals = np.array([np.nan if p.get(key) is None else p[key] for p in ok], float)
            good = np.isfinite(vals)
            if good.sum() < 3:
                continue
            s = sigma_isochoric if iso else sigma
            dx = nodes[:, None, :] - self.xy[None, good, :]
            w = np.exp(-0.5 * (dx ** 2).sum(-1) / s ** 2)
            z = (w @ vals[good]) / w.sum(1)
            self._interp[name] = mtri.CubicTriInterpolator(tri, z, kind="geom")

    @classmethod
    def load(cls, path: str | Path | None = None, **kw) -> "Chart":
        """The chart of a study dataset (``design study`` writes them); ChartError for a file
        that is not one."""
        path = Path(path) if path else default_dataset()
        data = _read_study(path)
        try:
            chart = cls(data["points"], **kw)
        except ChartError:
            raise
        except Exception as e:  # noqa: BLE001 - numbers of a foreign file that make no chart
            raise ChartError(f"{path}: its points do not make a chart "
                             f"({type(e).__name__}: {e})") from None
        chart.provenance = data.get("provenance", {})
        chart.path = str(path)
        return chart

    # --- geometry of the plane ------------------------------------------------------------
    def _hysteretic(self, uv: np.ndarray) -> np.ndarray:
        """p_max - p_min (bilinear on the grid, extrapolated) at normalised points."""
        return self._hyst(np.column_stack([uv[:, 1], uv[:, 0]]))

    def normalise(self, theta_deg, ts_over_ro):
        return ((np.asarray(theta_deg, float) - self.lo[0]) / self.span[0],
                (np.asarray(ts_over_ro, float) - self.lo[1]) / self.span[1])

    @property
    def quantities(self) -> list[str]:
        """The quantities this study has data for."""
        return [q for q in QUANTITIES
                if q in self._interp or all(x in self._interp for x in DERIVED.get(q, ("-",)))]

    def value(self, name: str, theta_deg, ts_over_ro):
        """A quantity at (theta_s in degrees, t_s/r_o); NaN outside the region."""
        if name in DERIVED and name in self.quantities:
            a, b = DERIVED[name]
            with np.errstate(divide="ignore", invalid="ignore"):
                return self.value(a, theta_deg, ts_over_ro) / self.value(b, theta_deg, ts_over_ro)
        if name not in self._interp:
            raise ChartError(f"no data for {name!r}: one of {', '.join(self.quantities)}")
        u, v = self.normalise(theta_deg, ts_over_ro)
        z = self._interp[name](u, v)
        return np.ma.filled(z.astype(float), np.nan)

    def sd(self, name: str, theta_deg, ts_over_ro):
        """A quantity's standard deviation (as ``value``): 0 for the model's chart, which
        knows no error of its own (a calibrated chart's is its discrepancy's)."""
        return np.zeros(np.broadcast(np.asarray(theta_deg), np.asarray(ts_over_ro)).shape)

    def field(self, name: str, n: int = 161):
        """(theta grid, t_s/r_o grid, values) on an n x n raster of the domain."""
        th = np.linspace(self.theta_axis[0], self.theta_axis[-1], n)
        ts = np.linspace(self.ts_axis[0], self.ts_axis[-1], n)
        T, S = np.meshgrid(th, ts)
        return T, S, self.value(name, T, S)

    def ranges(self) -> dict:
        """The smallest and largest value of each quantity over the region."""
        out = {}
        for name in self.quantities:
            z = self.field(name, 121)[2]
            if np.isfinite(z).any():
                out[name] = (float(np.nanmin(z)), float(np.nanmax(z)))
        return out

    # --- inverse design ---------------------------------------------------------------------
    def intersections(self, name_a: str, level_a: float, name_b: str, level_b: float,
                      n: int = 161):
        """Every (theta_deg, ts_over_ro) where both quantities take their levels."""
        from contourpy import contour_generator

        T, S, A = self.field(name_a, n)
        B = self.field(name_b, n)[2]
        la = contour_generator(T, S, A).lines(level_a)
        lb = contour_generator(T, S, B).lines(level_b)
        found = []
        for p in la:
            for q in lb:
                found += _segment_crossings((np.asarray(p) - self.lo) / self.span,
                                            (np.asarray(q) - self.lo) / self.span)
        # the crossings of one contour pair are found once per segment pair: merge neighbours
        merged = []
        for x, y in found:
            if all(math.hypot(x - a, y - b) > 0.01 for a, b in merged):
                merged.append((x, y))
        return [(float(self.lo[0] + x * self.span[0]), float(self.lo[1] + y * self.span[1]))
                for x, y in sorted(merged)]

    def design(self, theta_deg: float, ts_over_ro: float, ro_mm: float) -> Design:
        """Every chart quantity and the threshold sensitivities at one geometry."""
        vals = {k: float(self.value(k, theta_deg, ts_over_ro)) for k in self.quantities}
        sens = {}
        for k in ("p_max", "p_min"):
            if k in self._interp:
                e_t, e_s = 0.25, 0.0025
                sens[f"d{k}_dtheta_per_deg"] = float(
                    (self.value(k, theta_deg + e_t, ts_over_ro)
                     - self.value(k, theta_deg - e_t, ts_over_ro)) / (2 * e_t))
                sens[f"d{k}_dts_over_ro"] = float(
                    (self.value(k, theta_deg, ts_over_ro + e_s)
                     - self.value(k, theta_deg, ts_over_ro - e_s)) / (2 * e_s))
        return Design(theta_deg, ts_over_ro, ts_over_ro * ro_mm, vals, sens, ro_mm)

    def invert(self, p_max_over_g: float, p_min_over_g: float, ro_mm: float = 10.0):
        """All geometries with these normalised thresholds (S6.2). ChartError, with the
        achievable range, when there is none."""
        designs = [self.design(t, s, ro_mm) for t, s in
                   self.intersections("p_max", p_max_over_g, "p_min", p_min_over_g)]
        if not designs:
            raise ChartError(self.unreachable(p_max_over_g, p_min_over_g))
        return designs

    def invert_four(self, p_max_kpa: float, p_min_kpa: float, dv_max_ul: float,
                    dv_min_ul: float) -> list[Design]:
        """S6.3: geometry, G and r_o for target isobaric thresholds (kPa) and isochoric
        volumes (µL): the p_min/p_max contour crossed with the dV_min/dV_max one; G and r_o
        then follow from p_max/G and dV_max/r_o^3 at each crossing."""
        for name, x in (("p_max", p_max_kpa), ("dV_max", dv_max_ul)):
            if not x > 0:
                raise ChartError(f"{name} must be positive, not {x}")
        out = []
        pr, vr = p_min_kpa / p_max_kpa, dv_min_ul / dv_max_ul
        for t, r in self.intersections("p_ratio", pr, "dv_ratio", vr):
            g = p_max_kpa / float(self.value("p_max", t, r))
            ro = (dv_max_ul / float(self.value("dv", t, r))) ** (1 / 3)
            out.append(replace(self.design(t, r, ro), g_kpa=g))
        if not out:
            rg = self.ranges()
            raise ChartError(
                f"no geometry has p_min/p_max = {pr:.3g} with dV_min/dV_max = {vr:.3g}; the "
                f"chart reaches p_min/p_max {rg['p_ratio'][0]:.3g} to {rg['p_ratio'][1]:.3g} "
                f"and dV_min/dV_max {rg['dv_ratio'][0]:.3g} to {rg['dv_ratio'][1]:.3g} (not "
                "every pair of them together)")
        return out

    def unreachable(self, p_max_over_g: float, p_min_over_g: float) -> str:
        r = self.ranges()
        (a0, a1), (b0, b1) = r["p_max"], r["p_min"]
        msg = (f"no geometry in the chart has p_max/G = {p_max_over_g:.4g} and p_min/G = "
               f"{p_min_over_g:.4g}; the chart reaches p_max/G {a0:.4g} to {a1:.4g} and "
               f"p_min/G {b0:.4g} to {b1:.4g} (ratio p_min/p_max "
               f"{r['p_ratio'][0]:.3g} to {r['p_ratio'][1]:.3g})")
        ratio = p_min_over_g / p_max_over_g if p_max_over_g else float("nan")
        if r["p_ratio"][0] <= ratio <= r["p_ratio"][1]:
            # p/G scales with 1/G: a material with G in this range brings the pair in reach
            g_lo, g_hi = p_max_over_g / a1, p_max_over_g / a0
            msg += (f". The ratio is achievable: with the same pressures, a material with G "
                    f"{g_lo:.3g} to {g_hi:.3g} times the current one puts p_max in range")
        else:
            msg += ". The ratio p_min/p_max is outside the chart: no material or radius helps"
        return msg


def _segment_crossings(p: np.ndarray, q: np.ndarray) -> list:
    """Intersections of two polylines (arrays of points), vectorised over segment pairs."""
    a, b = p[:-1], p[1:]
    c, d = q[:-1], q[1:]
    r = b - a
    s = d - c
    den = r[:, None, 0] * s[None, :, 1] - r[:, None, 1] * s[None, :, 0]
    ac = c[None, :, :] - a[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ac[..., 0] * s[None, :, 1] - ac[..., 1] * s[None, :, 0]) / den
        u = (ac[..., 0] * r[:, None, 1] - ac[..., 1] * r[:, None, 0]) / den
    hit = np.isfinite(t) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    i, j = np.nonzero(hit)
    pts = a[i] + t[i, j, None] * r[i]
    return [tuple(x) for x in pts]
