"""Figures that are read by looking: the Fig. S24 heat maps of the sequence statistics."""

from __future__ import annotations

import math
from pathlib import Path


def _plt():
    """matplotlib's pyplot, headless (Agg): figures are files here, never windows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt

_OFFSETS = [(5, 4, "left"), (5, -12, "left"), (-5, 4, "right"), (-5, -12, "right"),
            (0, 9, "center"), (0, -17, "center"), (9, -4, "left"), (-9, -4, "right")]


def _overlaps(a, b, slack: float = 0.5) -> bool:
    return (min(a.x1, b.x1) - max(a.x0, b.x0) > slack
            and min(a.y1, b.y1) - max(a.y0, b.y0) > slack)


def _label_marks(fig, ax, marks, clabels) -> None:
    """Name each mark beside it where the name touches no other text and stays inside the
    axes: ``marks`` (label, x, y, color), the most important first; ``clabels``: the contour
    labels, which give way (one a name cannot avoid is removed, and so is one drawn over
    another)."""
    fig.draw_without_rendering()
    renderer = fig.canvas.get_renderer()
    kept, placed = [], []
    for t in clabels:
        box = t.get_window_extent(renderer)
        if any(_overlaps(box, k) for _, k in kept):
            t.set_visible(False)  # (the contour set draws its labels itself: hide, not remove)
        else:
            kept.append((t, box))
    inside = ax.get_window_extent(renderer)
    for label, x, y, color in marks:
        best = None
        for scale in (1, 2, 3):
            for dx, dy, ha in _OFFSETS:
                a = ax.annotate(label, (x, y), xytext=(dx * scale, dy * scale),
                                textcoords="offset points", fontsize=8, color=color, ha=ha)
                box = a.get_window_extent(renderer)
                clash = [t for t, k in kept if _overlaps(box, k)]
                fits = (box.x0 >= inside.x0 and box.x1 <= inside.x1 and box.y0 >= inside.y0
                        and box.y1 <= inside.y1 and not any(_overlaps(box, p) for p in placed))
                if fits and not clash:
                    if best is not None:
                        best[0].remove()
                    best = (a, box, [])
                    break
                if fits and (best is None or len(clash) < len(best[2])):
                    if best is not None:
                        best[0].remove()
                    best = (a, box, clash)
                else:
                    a.remove()
            if best is not None and not best[2]:
                break
        if best is None:  # nowhere inside: the first place, outside the axes if need be
            a = ax.annotate(label, (x, y), xytext=_OFFSETS[0][:2], textcoords="offset points",
                            fontsize=8, color=color)
            best = (a, a.get_window_extent(renderer), [])
        a, box, clash = best
        for t in clash:  # a contour label gives way to a design's name
            t.set_visible(False)
        kept = [(t, k) for t, k in kept if t not in clash]
        placed.append(box)


def plot_s24(cells: list[dict], path: str | Path):
    """Three panels like Fig. S24: alpha, log10 mu and log10 eta over (n, h). PNG or SVG."""
    plt = _plt()
    import numpy as np

    n_max = max(c["n"] for c in cells)
    grids = {k: np.full((n_max, n_max), np.nan) for k in ("alpha", "mu", "eta")}
    for c in cells:
        i, j = c["h"] - 1, c["n"] - 1
        grids["alpha"][i, j] = c["alpha"]
        if c["mu"]:
            grids["mu"][i, j] = math.log10(c["mu"])
        if c["eta"]:
            grids["eta"][i, j] = math.log10(c["eta"])
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6), constrained_layout=True)
    titles = {"alpha": "A  fraction playable  α", "mu": "B  log10 μ (solutions per playable)",
              "eta": "C  log10 η (explored / (h!)²)"}
    cmaps = {"alpha": "viridis", "mu": "magma", "eta": "cividis"}
    for ax, key in zip(axes, ("alpha", "mu", "eta")):
        im = ax.imshow(grids[key], origin="lower", cmap=cmaps[key], aspect="auto",
                       extent=(0.5, n_max + 0.5, 0.5, n_max + 0.5))
        ax.set_xlabel("sequence length n")
        ax.set_ylabel("distinct symbols h")
        ax.set_title(titles[key], loc="left")
        fig.colorbar(im, ax=ax, shrink=0.85)
        if key == "alpha":
            a = np.nan_to_num(grids["alpha"], nan=1.0)
            ax.contour(np.arange(1, n_max + 1), np.arange(1, n_max + 1), a, levels=[0.5, 0.999],
                       colors="white", linewidths=1)
            for n in range(1, n_max + 1):
                col = grids["alpha"][:, n - 1]
                if np.nanmin(col) < 1:
                    h = int(np.nanargmin(col)) + 1
                    ax.plot(n, h, marker="D", color="white", markersize=4)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return fig


def plot_chart(chart, path: str | Path, *, quantities=("p_max", "p_min"), markers=(),
               reference=(), ro_mm: float | None = None, g_kpa: float | None = None):
    """The selection chart in the style of Fig. 3B / S17-S20: contours of each quantity over
    (theta_s, t_s/r_o), the region's boundary, the bistable part hatched (p_min < 0), on the
    p_min chart the part whose p_min state is folded through itself, the study's points, and
    an inset of the achievable (p_max, p_min) range. ``markers``:
    (label, theta_deg, ts_over_ro) to place, as in Fig. S25; ``reference``: the same, drawn
    in grey (the paper's geometries, to compare). PNG or SVG by the suffix."""
    plt = _plt()
    import numpy as np

    from .chart import QUANTITIES

    quantities = [q for q in quantities if q in chart.quantities]
    reach = "p_max" in chart.quantities and "p_min" in chart.quantities
    n = len(quantities)
    ncol = min(n, 3)
    nrow = -(-n // ncol)
    # the achievable (p_max, p_min) range gets a panel of its own beside the first row (as an
    # inset it covered part of a chart)
    widths = [1.0] * ncol + ([0.62] if reach else [])
    fig, axes = plt.subplots(nrow, len(widths), figsize=(4.9 * sum(widths), 4.6 * nrow),
                             constrained_layout=True, squeeze=False,
                             gridspec_kw={"width_ratios": widths})
    reach_ax = axes[0, -1] if reach else None
    for ax in axes[1:, -1] if reach else ():
        ax.set_visible(False)
    axes = axes[:, :ncol] if reach else axes
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    lo, span = chart.lo, chart.span
    labelled = []
    for ax, name in zip(axes.ravel(), quantities):
        T, S, Z = chart.field(name)
        finite = Z[np.isfinite(Z)]
        levels = np.linspace(finite.min(), finite.max(), 12) if finite.size else 10
        cf = ax.contourf(T, S, Z, levels=levels, cmap="viridis")
        cs = ax.contour(T, S, Z, levels=levels[::2], colors="k", linewidths=0.6)
        ax.clabel(cs, fmt="%.3g", fontsize=8)
        fig.colorbar(cf, ax=ax, label=QUANTITIES[name][1])
        pmin = chart.field("p_min")[2] if "p_min" in chart.quantities else None
        if pmin is not None and np.nanmin(pmin) < 0:
            ax.contourf(T, S, np.where(pmin < 0, 1.0, np.nan), levels=[0.5, 1.5],
                        hatches=["//"], colors="none")
            ax.contour(T, S, pmin, levels=[0.0], colors="w", linewidths=1.2, linestyles="--")
        if name == "p_min" and "fold" in chart.quantities:
            # where the p_min state is folded through itself (no self-contact in the model)
            F = chart.field("fold")[2]
            if np.nanmax(F) >= 0.5:
                ax.contour(T, S, F, levels=[0.5], colors="m", linewidths=1.2, linestyles=":")
                ax.plot([], [], "m:", lw=1.2, label="p_min state folded through itself")
                ax.legend(loc="lower left", fontsize=8, framealpha=0.85)
        for b in chart.boundary:
            ax.plot(lo[0] + b[:, 0] * span[0], lo[1] + b[:, 1] * span[1], "r-", lw=1.5)
        pts = np.array([[p["theta_deg"], p["ts_over_ro"]] for p in chart.points])
        ax.plot(pts[:, 0], pts[:, 1], ".", ms=2, color="0.3")
        measured = getattr(chart, "measured", None)
        if measured is not None and name in ("p_max", "p_min"):
            # a calibrated chart: its standard deviation, and the actuators it was fitted to
            SD = chart.sd(name, T, S)
            if np.nanmax(SD) > 0:
                sl = np.quantile(SD[np.isfinite(SD)], [0.1, 0.5, 0.9])
                sl = np.unique(np.round(sl, 4 - int(np.floor(np.log10(max(sl[1], 1e-9))))))
                cs_sd = ax.contour(T, S, SD, levels=sl, colors="w", linewidths=0.8,
                                   linestyles=":")
                ax.clabel(cs_sd, fmt="sd %.2g", fontsize=7)
            ax.plot([m.theta_deg for m in measured], [m.ts_over_ro for m in measured], "^",
                    mfc="k", mec="w", ms=6, label=f"measured ({len(measured)})")
            ax.legend(loc="upper left", fontsize=8, framealpha=0.85)
        named = []
        for marks, style, color in ((reference, "s", "0.55"), (markers, "o", "r")):
            for label, t, s in marks:
                ax.plot(t, s, style, mfc="w", mec=color, ms=7)
                named.append((label, t, s, color))
        labelled.append((ax, named[::-1], cs.labelTexts))  # the built design named first
        ax.set_xlabel(r"$\theta_s$ (deg)")
        ax.set_ylabel(r"$t_s/r_o$")
        ax.set_xlim(lo[0], lo[0] + span[0])
        ax.set_ylim(lo[1], lo[1] + span[1])
        ax.set_title(QUANTITIES[name][1] + (" calibrated" if measured is not None and name
                                             in ("p_max", "p_min") else ""))
    if reach_ax is not None:  # every (p_max, p_min) the region reaches, as in Fig. 4D
        a = chart.field("p_max", 81)[2].ravel()
        b = chart.field("p_min", 81)[2].ravel()
        ok = np.isfinite(a) & np.isfinite(b)
        scale, unit = (g_kpa, "kPa") if g_kpa else (1.0, "/G")
        reach_ax.plot(a[ok] * scale, b[ok] * scale, ".", ms=1, color="C1")
        reach_ax.set_xlabel(f"p_max {unit}")
        reach_ax.set_ylabel(f"p_min {unit}")
        reach_ax.set_title("achievable")
    for ax, named, clabels in labelled:
        _label_marks(fig, ax, named, clabels)
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return fig


def plot_shapes(model, curve, path: str | Path):
    """The deformed cross-section at the states that make the cycle (PNG or SVG by the suffix):
    on inflation at p_max, just after the isochoric snap and at the end; on deflation at p_min,
    just after the snap back and at the end (without a snap: a quarter, half and three quarters
    of the way up, and the ends); beside the PV curve with those states marked.
    The cavity surface is red, magenta where the state's surface crosses itself (a fold the
    model lets pass through). Needs ``simulate(..., keep_states=True)``."""
    plt = _plt()
    import numpy as np

    from .shell.model import thresholds

    if not curve.states:
        raise ValueError("the curve has no states: simulate(..., keep_states=True)")
    ro, G = model.g.ro_mm, model.material.g_kpa
    ro3 = ro ** 3
    t = thresholds(curve)

    def nearest(stroke, key):
        """The recorded state nearest the threshold in (V, p): a folded path can pass the
        same volume more than once."""
        v, p = t[f"v_p{key}_over_ro3"], t[f"p_{key}_over_g"]
        if v is None or p is None:
            return None
        d = getattr(curve, stroke)
        return int(np.argmin(np.hypot(d["v"] / ro3 - v, 20.0 * (d["p"] / G - p))))

    def after(stroke, v_snap, last):
        """The state a snap landed on: the row after the one it started from."""
        if v_snap is None:
            return None
        v = getattr(curve, stroke)["v"]
        at = np.flatnonzero(np.isclose(v, v_snap, rtol=0.0, atol=1e-9 * ro3))
        k = (at[-1] if last else at[0]) if at.size else int(np.argmin(np.abs(v - v_snap)))
        return min(int(k) + 1, v.size - 1)

    picks = [("infl", "p_max", nearest("infl", "max")),
             ("infl", "after ▶", after("infl", curve.v_snap_infl, last=False)),
             ("infl", "end of inflation", curve.infl["v"].size - 1),
             ("defl", "p_min", nearest("defl", "min")),
             ("defl", "after ◀", after("defl", curve.v_snap_defl, last=True)),
             ("defl", "end of deflation", curve.defl["v"].size - 1)]
    picks = [p for p in picks if p[2] is not None]
    if curve.v_snap_infl is None:  # no snap: show the way up instead
        n = curve.infl["v"].size
        picks = [("infl", f"{name} of inflation", max(0, round(n * f) - 1))
                 for name, f in (("a quarter", 0.25), ("half", 0.5), ("three quarters", 0.75))
                 ] + picks
    fig = plt.figure(figsize=(16, 6.4), constrained_layout=True)
    gs = fig.add_gridspec(2, 4)
    pv = fig.add_subplot(gs[:, 0])
    for stroke, style in (("infl", "C0-"), ("defl", "C1--")):
        d = getattr(curve, stroke)
        pv.plot(d["v"] / ro3, d["p"] / G, style, lw=1, label="inflation" if stroke == "infl"
                else "deflation")
    pv.set_xlabel("V / r_o³ (added)")
    pv.set_ylabel("p / G")
    pv.legend(fontsize=7)
    rz = model.rz
    frames = [rz + curve.states[stroke][k][:, ::-1] for stroke, _, k in picks]
    allp = np.vstack(frames)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    pad = 0.05 * (hi - lo).max()
    edges = model.fmesh.cells[:, [0, 1, 2, 3, 0]]
    for i, ((stroke, label, k), pts) in enumerate(zip(picks, frames)):
        d = getattr(curve, stroke)
        v, p = d["v"][k] / ro3, d["p"][k] / G
        folded = bool(d["fold"][k])
        pv.plot(v, p, "ko", ms=4)
        pv.annotate(str(i + 1), (v, p), xytext=(3, 3), textcoords="offset points", fontsize=8)
        ax = fig.add_subplot(gs[i // 3, 1 + i % 3])
        for e in edges:
            ax.plot(pts[e, 0], pts[e, 1], "-", color="0.6", lw=0.3)
        surf = pts[model.path_nodes]
        ax.plot(surf[:, 0], surf[:, 1], "-", color="m" if folded else "r", lw=1.2)
        ax.set_aspect("equal")
        ax.set_xlim(min(lo[0], 0) - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_title(f"{i + 1}  {label}: V/r_o³ {v:.2f}, p/G {p:.4f}"
                     + ("  (folded through itself)" if folded else ""), fontsize=8,
                     color="m" if folded else "k")
        ax.tick_params(labelsize=6)
        if i % 3 == 0:
            ax.set_ylabel("z (mm)", fontsize=7)
        if i // 3 == 1 or len(picks) <= 3:
            ax.set_xlabel("r (mm)", fontsize=7)
    fig.suptitle(f"θ_s {model.g.theta_deg:g}°, t_s/r_o {model.g.ts_mm / ro:.3g}: "
                 "cross-sections (cavity surface in red)", fontsize=9)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return fig


def plot_preisach(chart, actuators, g_kpa: float, path: str | Path, *, candidates=None,
                  s_max=(), s_min=()):
    """Fig. 4D: designed thresholds in the Preisach plane (p_max across, p_min up, kPa) over
    the region conical shells of the chart reach at shear modulus ``g_kpa``, and the part of it
    the S8 constraints allow (``candidates``: :func:`demonstrator.allowed`'s arrays).
    ``actuators``: objects with ``name``, ``p_max_kpa``, ``p_min_kpa``; their ranks along each
    axis are s_max and s_min. PNG or SVG by the suffix."""
    plt = _plt()
    import numpy as np

    fig, ax = plt.subplots(figsize=(5.6, 5.0), constrained_layout=True)
    a = chart.field("p_max", 121)[2].ravel() * g_kpa
    b = chart.field("p_min", 121)[2].ravel() * g_kpa
    ok = np.isfinite(a) & np.isfinite(b)
    ax.plot(a[ok], b[ok], ".", ms=2, color="0.82", label="conical shells (chart)")
    if candidates is not None and len(candidates["p_max"]):
        ax.plot(candidates["p_max"], candidates["p_min"], ".", ms=2, color="C0", alpha=0.35,
                label="within the S8 limits")
    hi = float(np.nanmax(a[ok])) if ok.any() else 1.0
    ax.plot([0, hi], [0, hi], "k:", lw=0.8, label="p_min = p_max")
    ax.axhline(0, color="k", lw=0.5)
    for i, act in enumerate(actuators):
        c = f"C{(i + 1) % 10}"
        ax.plot(act.p_max_kpa, act.p_min_kpa, "o", ms=8, mfc=c, mec="k")
        ax.annotate(act.name, (act.p_max_kpa, act.p_min_kpa), xytext=(5, 4),
                    textcoords="offset points", fontsize=9)
    ax.set_xlabel("p_max (kPa)")
    ax.set_ylabel("p_min (kPa)")
    title = "designed thresholds in the Preisach plane"
    if s_max:
        title += f"\ns_max {' '.join(s_max)}   s_min {' '.join(s_min)}"
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper left", markerscale=3)
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return fig


def plot_yield(results: dict, path: str | Path):
    """The yield of each placement with its 95 % interval, and the neighbouring thresholds
    that most often ended too close in the builds that failed. ``results``: placement name ->
    :meth:`closedloop.YieldResult.as_dict`."""
    plt = _plt()

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True,
                               gridspec_kw={"width_ratios": [1, 2]})
    names = list(results)
    for i, name in enumerate(names):
        p, lo, hi = results[name]["yield"]
        a.bar(i, 100 * p, color=f"C{i}", alpha=0.8)
        a.errorbar(i, 100 * p, yerr=[[100 * (p - lo)], [100 * (hi - p)]], color="k",
                   capsize=6)
        a.text(i, 100 * p / 2, f"{100 * p:.1f} %", ha="center", color="w", fontsize=9)
    a.set_xticks(range(len(names)), names)
    a.set_ylim(0, 105)
    a.set_ylabel("builds that play the melody (%)")
    a.set_title(f"yield, {results[names[0]]['builds']} builds each (95 % interval)", fontsize=9)
    rows = []
    for i, name in enumerate(names):
        for pair, k in list(results[name]["failing_pairs"].items())[:6]:
            rows.append((f"{name}: {pair}", k, f"C{i}"))
    if rows:
        b.barh(range(len(rows)), [r[1] for r in rows], color=[r[2] for r in rows], alpha=0.8)
        b.set_yticks(range(len(rows)), [r[0] for r in rows], fontsize=8)
        b.invert_yaxis()
        b.set_xlabel("failed builds in which this pair ended closer than the gap")
    else:
        b.text(0.5, 0.5, "no build failed", ha="center", va="center", transform=b.transAxes)
        b.set_axis_off()
    b.set_title("where the failed builds went wrong", fontsize=9)
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return fig
