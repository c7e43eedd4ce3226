"""The paper's figures of each kind of run, drawn from a run's record and its analysis.

Each function takes arrays, the analysis dict and a target: a file path (a PNG or SVG is
written, matplotlib headless, Agg) or the caller's matplotlib axes to draw into (one
``Axes``, or a sequence of as many as the figure has panels; nothing is saved and the
backend is left alone: a notebook's stays inline). No other file access.
"""

from __future__ import annotations

import os

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def is_path(target) -> bool:
    return isinstance(target, (str, os.PathLike))


def canvas(target, panels: int, figsize: tuple):
    """(figure, list of ``panels`` axes) to draw on: a new figure of one row for a file path,
    else the caller's axes (ValueError unless there are exactly ``panels`` of them)."""
    if is_path(target):
        fig, axes = _plt().subplots(1, panels, figsize=figsize, constrained_layout=True,
                                    squeeze=False)
        return fig, list(axes[0])
    axes = [target] if hasattr(target, "plot") else list(target)
    if len(axes) != panels or not all(hasattr(a, "plot") for a in axes):
        raise ValueError(f"this figure draws {panels} panel(s): give a file path, "
                         + ("one matplotlib Axes" if panels == 1 else f"{panels} Axes"))
    return axes[0].figure, axes


def save(fig, target):
    """Save and close ``fig`` where ``target`` is a path; returns it (its layout can still
    be asked for, as the tests do)."""
    if is_path(target):
        fig.savefig(target, dpi=150)
        _plt().close(fig)
    return fig


def _curves(ax, m: dict, mask, label: str | None, color) -> None:
    """The inflation and deflation strokes of the rows in ``mask``, thin, one colour."""
    for s in np.unique(m["stroke"][mask]):
        r = mask & (m["stroke"] == s)
        ax.plot(m["volume_ul"][r], m["p_kpa"][r], color=color, lw=0.7, alpha=0.8,
                label=label)
        label = None


def _segment_curves(ax, m: dict, segments: list[dict], label, cmap, span: float = 1.0) -> None:
    """Every segment's strokes in a colour of its own; ``label(k, seg)`` names it."""
    for k, seg in enumerate(segments):
        c0, n = seg["first_cycle"], seg["cycles"]
        mask = (m["cycle"] >= c0) & (m["cycle"] < c0 + n)
        _curves(ax, m, mask, label(k, seg), cmap(span * k / max(1, len(segments) - 1)))


def threshold_points(analysis: dict) -> list[tuple[str, float, float]]:
    """Where the cycle-average curves reach p_max and p_min: (key, volume µL, pressure kPa)
    each. p_max is the loading curve's maximum before the inflation snap (▶), p_min the
    unloading curve's minimum above the deflation snap (◀); ΔV at either is the snap's
    volume jump, not where it starts."""
    iso = analysis.get("isochoric") or {}
    out = []
    for key, name, edge, pick in (("p_max_kpa", "loading", "v_inflation_ul", np.argmax),
                                  ("p_min_kpa", "unloading", "v_deflation_ul", np.argmin)):
        cur = (analysis.get("curve") or {}).get(name)
        if analysis.get(key) is None or not cur:
            continue
        v, p = np.asarray(cur["volume_ul"], float), np.asarray(cur["p_kpa"], float)
        e = iso.get(edge)
        m = np.isfinite(v) & np.isfinite(p)
        if e is not None:
            m &= (v < e) if key == "p_max_kpa" else (v > e)
        if m.any():
            i = np.flatnonzero(m)[pick(p[m])]
            out.append((key, float(v[i]), float(analysis[key])))
    return out


def pv_figure(volume_ul, p_kpa, direction, analysis: dict, path: str, title: str = ""):
    """PV curve (Fig. 2A style): every step, the cycle average, the thresholds marked."""
    fig, (ax,) = canvas(path, 1, (6.4, 4.4))
    v, p, d = (np.asarray(a) for a in (volume_ul, p_kpa, direction))
    ax.plot(v[d > 0], p[d > 0], ".", ms=1.5, color="tab:blue", alpha=0.35, label="inflation")
    ax.plot(v[d < 0], p[d < 0], ".", ms=1.5, color="tab:orange", alpha=0.35, label="deflation")
    for name, c in (("loading", "tab:blue"), ("unloading", "tab:orange")):
        cur = analysis.get("curve", {}).get(name)
        if cur:
            ax.plot(cur["volume_ul"], cur["p_kpa"], color=c, lw=1.4)
    for key, v_at, p_at in threshold_points(analysis):
        ax.plot(v_at, p_at, "^" if key == "p_max_kpa" else "v", color="k", ms=7,
                label=f"{key.split('_kpa')[0]} {p_at:.2f} kPa")
    ax.set_xlabel("volume ΔV (µL)")
    ax.set_ylabel("pressure p (kPa)")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    return save(fig, path)


def sweep_figure(m: dict, segments: list[dict], analysis: dict, path: str):
    """Fig. S6: A the PV curves at each flow rate (duration in the legend); B the isobaric
    and isochoric thresholds against rate with their spread, inflation on the left axis and
    deflation on the right, the noise level as a band, and the fitted slopes."""
    from matplotlib import colormaps

    fig, (a, b) = canvas(path, 2, (12, 4.6))
    cmap = colormaps["viridis"]
    rows = analysis["flows"]

    def label(k, seg):
        dur = rows[k].get("duration_s")
        return f"Q = {seg['rate_ul_s']:g} µL/s" + (f", T = {dur:.0f} s" if dur else "")

    _segment_curves(a, m, segments, label, cmap)
    a.set_xlabel("volume ΔV (µL)")
    a.set_ylabel("pressure p (kPa)")
    a.set_title("A  PV curves against flow rate")
    a.legend(fontsize=8)
    q = np.array([r["rate_ul_s"] for r in rows], float)

    def col(key):
        return np.array([np.nan if r.get(key) is None else r[key] for r in rows], float)

    b2 = b.twinx()
    for ax, key, color, mk, name in ((b, "p_max", "tab:blue", "^", "p_max (inflation)"),
                                     (b2, "p_min", "tab:orange", "v", "p_min (deflation)")):
        y, e = col(f"{key}_kpa"), col(f"{key}_std_kpa")
        ax.errorbar(q, y, yerr=np.nan_to_num(e), fmt=mk + "-", color=color, capsize=3,
                    label=name)
        noise = np.nanmedian(col("noise_kpa"))
        if np.isfinite(noise) and np.isfinite(np.nanmean(y)):
            ax.axhspan(np.nanmean(y) - noise / 2, np.nanmean(y) + noise / 2, color=color,
                       alpha=0.08)
        slope = analysis.get(f"slope_{key}_kpa_per_ul_s")
        if slope:
            ax.plot([], [], " ", label=f"d{key}/dQ = {slope[0]:.2e} ± {slope[1]:.1e} kPa·s/µL")
        ax.set_ylabel(f"{key} (kPa)", color=color)
    # both axes on one scale, different offsets (as in Fig. S6B)
    lo, hi = b.get_ylim()
    lo2, hi2 = b2.get_ylim()
    span = max(hi - lo, hi2 - lo2)
    b.set_ylim((lo + hi - span) / 2, (lo + hi + span) / 2)
    b2.set_ylim((lo2 + hi2 - span) / 2, (lo2 + hi2 + span) / 2)
    b.set_xlabel("flow rate Q (µL/s)")
    b.set_title("B  thresholds against flow rate (band: noise level)")
    h1, l1 = b.get_legend_handles_labels()
    h2, l2 = b2.get_legend_handles_labels()
    b.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper left")
    return save(fig, path)


def load_figure(m: dict, segments: list[dict], analysis: dict, path: str):
    """Fig. S7: A the PV curves under each load; B p_max and p_min against F_y, measured
    (markers, spread as bars) and the first-order model of S5.3 from the unloaded curve
    (dashed), with both slopes in the legend."""
    from matplotlib import colormaps

    fig, (a, b) = canvas(path, 2, (12, 4.6))
    cmap = colormaps["plasma"]
    rows = analysis["loads"]
    _segment_curves(a, m, segments,
                    lambda k, seg: f"{seg['mass_g']:g} g, F_y = {seg['f_y_n']:.2f} N", cmap, 0.85)
    a.set_xlabel("volume ΔV (µL)")
    a.set_ylabel("pressure p (kPa)")
    a.set_title("A  PV curves under an apex load")
    a.legend(fontsize=8)
    f = np.array([r["f_y_n"] for r in rows], float)
    for key, color, mk in (("p_max", "tab:blue", "^"), ("p_min", "tab:orange", "v")):
        y = np.array([np.nan if r.get(f"{key}_kpa") is None else r[f"{key}_kpa"] for r in rows])
        e = np.array([r.get(f"{key}_std_kpa") or 0.0 for r in rows])
        s = analysis.get(f"d{key.replace('_', '')}_dfy_kpa_per_n", {})
        meas = s.get("measured")
        lab = key + (f": measured {meas[0]:.2f} ± {meas[1]:.2f} kPa/N" if meas else "")
        b.errorbar(f, y, yerr=e, fmt=mk + "-", color=color, capsize=3, label=lab)
        model = s.get("model")
        base = [r for r in rows if r["f_y_n"] == 0 and r.get(f"{key}_kpa") is not None]
        if model is not None and base:
            ff = np.linspace(0, max(f.max(), 1e-9), 20)
            b.plot(ff, base[0][f"{key}_kpa"] + model * ff, "--", color=color,
                   label=f"{key}: first-order model {model:.2f} kPa/N")
    b.set_xlabel("apex force F_y (N)")
    b.set_ylabel("threshold (kPa)")
    b.set_title("B  isobaric thresholds against load")
    b.legend(fontsize=7)
    return save(fig, path)


def fatigue_figure(m: dict, pv_cycles: int, analysis: dict, path: str):
    """Fig. 2B: (i) p_max and p_min after N loading cycles, each on its own scale with its
    N = 0 value dashed; (ii) the PV curves of the first and the last characterisation."""
    if is_path(path):
        fig = _plt().figure(figsize=(11, 4.6), constrained_layout=True)
        grid = fig.add_gridspec(2, 2)
        top = fig.add_subplot(grid[0, 0])
        panels = [top, fig.add_subplot(grid[1, 0], sharex=top), fig.add_subplot(grid[:, 1])]
    else:
        fig, panels = canvas(path, 3, ())
    axes = {"p_max": panels[0], "p_min": panels[1]}
    a2 = panels[2]
    chars = analysis["characterisations"]
    n = np.array([c["cycle"] for c in chars], float)
    for q, color, mk in (("p_max", "tab:blue", "^"), ("p_min", "tab:orange", "v")):
        ax = axes[q]
        y = np.array([np.nan if c[f"{q}_kpa"] is None else c[f"{q}_kpa"] for c in chars])
        e = np.array([c.get(f"{q}_std_kpa") or 0.0 for c in chars])
        ax.errorbar(n, y, yerr=e, fmt=mk, color=color, ms=6, capsize=3, label=q)
        n0 = (analysis.get("n0") or {}).get(f"{q}_kpa")
        if n0 is not None:
            ax.axhline(n0, color=color, ls="--", lw=1, label="N = 0")
        ax.set_ylabel(f"{q} (kPa)")
        ax.legend(fontsize=8, loc="best")
        ax.set_xscale("symlog", linthresh=1.0)
    axes["p_min"].set_xlabel("loading cycles N")
    stop = analysis.get("stopped")
    axes["p_max"].set_title(
        f"{analysis['cycles_completed']:,} of {analysis['cycles_planned']:,} loading cycles"
        + (f" (stopped: {stop})" if stop else ""), fontsize=9)
    first, last = chars[0], chars[-1]
    for c, color in ((first, "tab:blue"), (last, "tab:red"))[:1 if last is first else 2]:
        k = c["characterisation"]  # its PV cycles are numbered through the campaign
        mask = (m["cycle"] >= k * pv_cycles) & (m["cycle"] < (k + 1) * pv_cycles)
        _curves(a2, m, mask, f"N = {c['cycle']:,}", color)
    a2.set_xlabel("volume ΔV (µL)")
    a2.set_ylabel("pressure p (kPa)")
    a2.set_title("PV curves, first and last characterisation", fontsize=9)
    a2.legend(fontsize=8)
    return save(fig, path)


def _rows(boxes, gap_px: float) -> list[int]:
    """A row for each label (0 the lowest), so that labels in one row keep ``gap_px`` apart:
    ``boxes`` (x0, x1) in display pixels, any order; each goes to the lowest row it fits."""
    ends: list[float] = []
    rows = [0] * len(boxes)
    for i in sorted(range(len(boxes)), key=lambda k: boxes[k][0]):
        x0, x1 = boxes[i]
        for r, end in enumerate(ends):
            if x0 >= end + gap_px:
                break
        else:
            r = len(ends)
            ends.append(-np.inf)
        ends[r] = x1
        rows[i] = r
    return rows


def _spread(centres, size: float) -> list[float]:
    """``centres`` moved apart, as little as needed, so that neighbours are ``size`` apart."""
    order = sorted(range(len(centres)), key=lambda k: centres[k])
    out = list(centres)
    for a, b in zip(order, order[1:]):
        out[b] = max(out[b], out[a] + size)
    return out


def piano_figure(t_s, p_kpa, keys: list[dict], analysis: dict, path: str):
    """Fig. 4F: the supply pressure against time, each actuator's thresholds as lines, every
    snap marked where its key closed (▲) or opened (▽), the notes played above (in as many
    rows as it takes for no two to touch)."""
    fig, (ax,) = canvas(path, 1, (12, 4.8))
    t = np.asarray(t_s, float)
    t0 = t[0] if t.size else 0.0
    ax.plot(t - t0, p_kpa, color="k", lw=0.8, label="supply pressure")
    th = analysis.get("thresholds") or {}
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    names = sorted(th, key=lambda n: th[n]["p_max_kpa"])
    color = {n: cmap(i % 10) for i, n in enumerate(names)}
    for n in names:
        ax.axhline(th[n]["p_max_kpa"], color=color[n], ls="--", lw=0.8)
        ax.axhline(th[n]["p_min_kpa"], color=color[n], ls=":", lw=0.8)
    top = max([th[n]["p_max_kpa"] for n in names] + [float(np.max(p_kpa)) if t.size else 1.0])
    presses = [k for k in keys if k["edge"] == "press"]
    for k in keys:
        x = k["t_s"] - t0
        c = color.get(k["note"], "tab:gray")
        if k["edge"] == "press":
            ax.plot(x, top * 1.04, "^", color=c, ms=5)
        else:
            ax.plot(x, top * 1.0, "v", color=c, ms=3, alpha=0.6)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("supply pressure (kPa)")
    ok = "all correct" if analysis.get("correct") else (
        f"wrong from note {analysis.get('first_wrong_note', 0) + 1}")
    ax.set_title(f"{len(analysis.get('played', []))} of {len(analysis.get('intended', []))} "
                 f"notes played, {ok}; step {analysis.get('step_s')} s", fontsize=10)
    labels = [ax.text(k["t_s"] - t0, 0, k["note"], color=color.get(k["note"], "tab:gray"),
                      fontsize=8, ha="center", va="bottom") for k in presses]
    right = [ax.text(1.005, th[n]["p_max_kpa"], f"{n} ▲", color=color[n], fontsize=8,
                     transform=ax.get_yaxis_transform(), va="center") for n in names]
    ax.set_ylim(-1, top * 1.1)
    fig.draw_without_rendering()  # the layout, so that the labels can be measured
    renderer = fig.canvas.get_renderer()
    boxes = [lab.get_window_extent(renderer) for lab in labels]
    rows = _rows([(b.x0, b.x1) for b in boxes], gap_px=2.0)
    row_px = max([b.height for b in boxes] + [1.0]) * 1.15
    px_per_kpa = ax.bbox.height / (top * 1.1 + 1)
    n_rows = max(rows, default=-1) + 1
    ax.set_ylim(-1, top * 1.08 + (n_rows * row_px + 4) / px_per_kpa)
    px_per_kpa = ax.bbox.height / (ax.get_ylim()[1] + 1)
    for lab, r in zip(labels, rows):
        lab.set_y(top * 1.07 + r * row_px / px_per_kpa)
    if right:  # the threshold names on the right, moved apart where lines are close
        h = max(lab.get_window_extent(renderer).height for lab in right) * 1.1 / px_per_kpa
        for lab, y in zip(right, _spread([th[n]["p_max_kpa"] for n in names], h)):
            lab.set_y(y)
    return save(fig, path)


def pv_family_figure(curves: list[tuple], path: str, title: str = ""):
    """Fig. 4E: the measured PV curves of several actuators on one axis, each in its colour
    with its thresholds marked. ``curves``: (name, volume_ul, p_kpa, analysis) each."""
    fig, (ax,) = canvas(path, 1, (7.0, 4.6))
    for i, (name, v, p, analysis) in enumerate(curves):
        c = f"C{i % 10}"
        ax.plot(np.asarray(v), np.asarray(p), lw=0.6, color=c, alpha=0.8, label=name)
        for key, v_at, p_at in threshold_points(analysis):
            ax.plot(v_at, p_at, "^" if key == "p_max_kpa" else "v", color=c, mec="k", ms=7)
    ax.set_xlabel("volume ΔV (µL)")
    ax.set_ylabel("pressure p (kPa)")
    ax.set_title(title or "measured PV curves (▲ p_max, ▼ p_min)")
    ax.legend(fontsize=8, ncol=2)
    return save(fig, path)
