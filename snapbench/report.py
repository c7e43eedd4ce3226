"""The closed loop's report: one self-contained HTML file (figures and MIDI embedded), each
step of the chain with what it decided and what it measured.

:func:`draw_figures` draws the report's figures from the demo's document alone (the designs,
the run files it names, the yield), so the figures a report shows can be drawn again, and
checked, from what the demo left; :func:`write_report` writes the page. A step the chain did
not reach has no section; the step that stopped it says why, in full.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

PAGE_PX = 1100  # the page's width: a wider figure is shown scaled down to it


def draw_figures(doc: dict, chart, folder: Path) -> dict:
    """The report's figures as far as the chain went: name -> (PNG path, Figure).

    ``chart``: the selection chart the designs were placed on; ``folder``: where the demo
    writes (the figures go beside its run files)."""
    from types import SimpleNamespace

    from .analysis.figures import pv_family_figure
    from .design.demonstrator import allowed
    from .design.figures import plot_chart, plot_preisach, plot_yield
    from .protocols import registry
    from .records import runfile

    folder = Path(folder)
    out: dict = {}
    designs = {k: [SimpleNamespace(**a) for a in v] for k, v in doc.get("designs", {}).items()}
    built = designs.get(doc["placement"])
    if built:
        other = [(f"{a.name} ({k})", a.theta_deg, a.ts_over_ro) for k, v in designs.items()
                 if k != doc["placement"] for a in v]
        path = folder / "chart.png"
        out["chart"] = (path, plot_chart(chart, path, reference=other, g_kpa=doc["g_kpa"],
                                         markers=[(a.name, a.theta_deg, a.ts_over_ro)
                                                  for a in built]))
        path = folder / "preisach.png"
        out["preisach"] = (path, plot_preisach(chart, built, doc["g_kpa"], path,
                                               candidates=allowed(chart, doc["g_kpa"]),
                                               s_max=doc.get("s_max", ()),
                                               s_min=doc.get("s_min", ())))
    if doc.get("actuators"):
        curves = []
        for a in doc["actuators"]:
            run = runfile.read(a["pv_run"])
            m = run.measurement()
            curves.append((a["name"], m["volume_ul"], m["p_kpa"], run.analysis or {}))
        path = folder / "pv.png"
        out["pv"] = (path, pv_family_figure(curves, str(path),
                                            "measured PV curves of the built actuators"))
    if doc.get("performance_run"):
        run = runfile.read(doc["performance_run"])
        path = folder / "piano.png"
        out["piano"] = (path, registry.get("piano").figure(run, run.analysis, str(path)))
    if doc.get("yield_detail"):
        path = folder / "yield.png"
        out["yield"] = (path, plot_yield(doc["yield_detail"], path))
    return out


def _img(path, alt: str) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode()
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def _table(head: list[str], rows: list[list]) -> str:
    th = "".join(f"<th>{html.escape(str(h))}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><tr>{th}</tr>{body}</table>"


def _f(x, nd=2) -> str:
    return "" if x is None else f"{x:.{nd}f}"


def _notes(intended: list, played: list) -> str:
    """The melody note for note, each played note green where it matches, red where not."""
    cells = []
    for i in range(max(len(intended), len(played))):
        want = intended[i] if i < len(intended) else "–"
        got = played[i] if i < len(played) else "–"
        cls = "ok" if want == got else "bad"
        cells.append(f'<span class="{cls}" title="note {i + 1}: intended {html.escape(str(want))}'
                     f', played {html.escape(str(got))}">{html.escape(str(got))}</span>')
    return " ".join(cells)


def _stopped_here(doc: dict, step: int) -> str:
    """The reason the chain stopped at ``step``, in full (the witness of an unplayable melody
    with it), or ""."""
    stop = doc.get("stopped")
    if not stop or stop["step"] != step:
        return ""
    text = f'<p class="bad"><b>Stopped here:</b> {html.escape(stop["reason"])}</p>'
    if step == 1 and doc.get("witness"):
        text += ("<p>Why no ordering of the thresholds plays it (the solver's witness):</p>"
                 f"<pre>{html.escape(doc['witness'])}</pre>")
    return text


def write_report(path: Path, report: dict) -> None:
    """Write ``report`` (``doc``: the demo's JSON; ``figures``: name -> PNG path) to ``path``."""
    doc, fig = report["doc"], report["figures"]
    parts = [f"<h1>snapbench demo: {len(doc['intended'])} notes, {doc['placement']} "
             f"placement</h1>"]
    verdict = ("played every note exactly" if doc.get("correct") else
               "did not play the melody" + (f": step {doc['stopped']['step']} "
                                            f"({doc['stopped']['what']})"
                                            if doc.get("stopped") else ""))
    parts.append(f'<p class="{"ok" if doc.get("correct") else "bad"}"><b>{verdict}</b>'
                 f" ({doc.get('seconds', '?')} s)</p>")
    tol = doc["tolerances"]
    parts.append(
        f"<p>{html.escape(doc['material'])}, G {doc['g_kpa']:g} kPa, r<sub>o</sub> "
        f"{doc['ro_mm']:g} mm. Tolerances: G scatter {100 * tol['g_sigma']:.1f} % (standard "
        f"deviation), machining ±{1000 * tol['machining_mm']:.0f} µm, mould alignment ≤ "
        f"{1000 * tol['alignment_mm']:.0f} µm; this build "
        + ("exactly as designed" if doc["nominal"] else f"drawn with seed {doc['seed']}")
        + ".</p>")
    parts.append("<p>Melody: " + html.escape(" ".join(doc["intended"])) + "</p>")
    if doc.get("world", "chart") != "chart":
        parts.append(f"<p>Simulated world <code>{html.escape(doc['world'])}</code>: the "
                     "actuators are built from a truth that is not the model's chart "
                     "(docs/calibration.md).</p>")
    rounds = doc.get("rounds") or []
    if len(rounds) > 1:
        parts.append("<h2>Rounds: design, build, measure, calibrate</h2>")
        rows = []
        for r in rounds:
            y = r.get("yield")
            here = Path(r["report"]).parent.name if r is not rounds[-1] else None
            rows.append([str(r["round"]),
                         html.escape(Path(r["calibration"]).name) if r["calibrated"]
                         else "the model's chart",
                         "every note" if r["correct"] else
                         (f"no: step {r['stopped']['step']} ({html.escape(r['stopped']['what'])})"
                          if r.get("stopped") else f"no ({r['played']} notes sounded)"),
                         "—" if not y else f"{100 * y[0]:.1f} % [{100 * y[1]:.1f}, "
                                           f"{100 * y[2]:.1f}]",
                         f'<a href="{html.escape(here)}/report.html">{html.escape(here)}</a>'
                         if here else "below"])
        parts.append(_table(["round", "designed on", "played", "yield (95 %)", "its report"],
                            rows))
        parts.append("<p>Each round after the first is designed on the chart calibrated by "
                     "every actuator measured before it (<code>design calibrate</code>); the "
                     "yield's builds take their thresholds from the world's truth. The rest "
                     "of this page is the last round.</p>")
    parts.append("<h2>1. Threshold orderings (S7)</h2>")
    if doc.get("s_max"):
        parts.append(f"<p>s<sub>max</sub> {' &lt; '.join(map(str, doc['s_max']))}<br>"
                     f"s<sub>min</sub> {' &lt; '.join(map(str, doc['s_min']))}</p>")
    parts.append(_stopped_here(doc, 1))
    if doc.get("designs") or doc.get("stopped", {}).get("step") == 2:
        parts.append("<h2>2. Placement and geometry (S6, S8)</h2>")
    for name, acts in doc.get("designs", {}).items():
        extra = ""
        if name == "rules":
            extra = (f" (lowest p_min at least {doc['rules_floor_kpa']:g} kPa"
                     + (f"; the sensitivity limits relaxed ×{doc['rules_relaxed']:g} to admit a "
                        "placement" if doc.get("rules_relaxed", 1) != 1 else "") + ")")
        parts.append(f"<h3>{name}{' (built)' if name == doc['placement'] else ''}{extra}</h3>")
        parts.append(_table(["note", "p_max kPa", "p_min kPa", "θ_s deg", "t_s/r_o"],
                            [[a["name"], _f(a["p_max_kpa"]), _f(a["p_min_kpa"]),
                              _f(a["theta_deg"]), _f(a["ts_over_ro"], 4)] for a in acts]))
    if "chart" in fig:
        parts.append("<p>The selection chart with the built design (red) and the other "
                     "placement (grey), as Fig. S25:</p>" + _img(fig["chart"], "chart"))
    if "preisach" in fig:
        parts.append("<p>The designed thresholds in the Preisach plane (Fig. 4D):</p>"
                     + _img(fig["preisach"], "Preisach plane"))
    parts.append(_stopped_here(doc, 2))
    if doc.get("actuators") or doc.get("stopped", {}).get("step") in (3, 4):
        parts.append("<h2>3–4. Manufactured and characterised (S2, S3.2)</h2>")
    if doc.get("actuators"):
        parts.append(_table(
            ["note", "G kPa (built)", "p_max design", "p_max true", "p_max measured",
             "p_min design", "p_min true", "p_min measured", "PV run", "chart caution"],
            [[a["name"], _f(a["g_kpa_true"], 0), _f(a["p_max_kpa_design"]),
              _f(a["p_max_kpa_true"]), _f(a["p_max_kpa_measured"]),
              _f(a["p_min_kpa_design"]), _f(a["p_min_kpa_true"]),
              _f(a["p_min_kpa_measured"]), html.escape(Path(a["pv_run"]).name),
              html.escape("; ".join(a.get("cautions", [])))]
             for a in doc["actuators"]]))
        parts.append("<p>Pressures in kPa: designed (the chart at the designed geometry), true "
                     "(the chart at the built geometry, times the built G: what the simulated "
                     "actuator has) and measured (its PV characterisation). The chart's "
                     "cautions are those of <code>design invert</code>: the simulated rig "
                     "takes the chart at its word there, a real actuator may not.</p>")
    if "pv" in fig:
        parts.append(_img(fig["pv"], "measured PV curves"))
    parts.append(_stopped_here(doc, 3) + _stopped_here(doc, 4))
    if doc.get("played") or doc.get("correct") or doc.get("stopped", {}).get("step") == 5:
        parts.append("<h2>5. Performance (S7.4, Fig. 4F)</h2>")
    if doc.get("played") or doc.get("correct"):
        parts.append(f"<p>measured orderings: s<sub>max</sub> "
                     f"{' &lt; '.join(doc.get('measured_s_max', []))}; s<sub>min</sub> "
                     f"{' &lt; '.join(doc.get('measured_s_min', []))}; {doc.get('steps')} "
                     f"steps</p>")
        parts.append(f'<p class="notes">{_notes(doc["intended"], doc["played"])}</p>')
    if "piano" in fig:
        parts.append(_img(fig["piano"], "performance timeline"))
    if doc.get("midi") and Path(doc["midi"]).exists():
        data = base64.b64encode(Path(doc["midi"]).read_bytes()).decode()
        parts.append(f'<p><a download="{html.escape(Path(doc["midi"]).name)}" '
                     f'href="data:audio/midi;base64,{data}">the performance as MIDI</a> '
                     f"(what the keys played)</p>")
    parts.append(_stopped_here(doc, 5))
    if doc.get("yield_detail"):
        parts.append("<h2>6. Yield under the tolerances</h2>")
        rows = []
        for name, y in doc["yield_detail"].items():
            p, lo, hi = y["yield"]
            rows.append([name, f"{y['played']} of {y['builds']}",
                         f"{100 * p:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]",
                         html.escape(", ".join(f"{k} {v}" for k, v in y["reasons"].items())),
                         html.escape(", ".join(f"{k} ({v})" for k, v in
                                               list(y["failing_pairs"].items())[:4]))])
        parts.append(_table(["placement", "played", "yield (95 %)", "why builds failed",
                             "pairs closer than the gap in failed builds"], rows))
        if "yield" in fig:
            parts.append(_img(fig["yield"], "yield"))
    style = (f"body{{font-family:sans-serif;max-width:{PAGE_PX}px;margin:2em auto;color:#222}}"
             "img{max-width:100%}table{border-collapse:collapse;margin:.5em 0}"
             "td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}"
             "pre{background:#f6f6f6;padding:.5em;overflow-x:auto}"
             ".ok{color:#070}.bad{color:#b00}.notes span{font-family:monospace}")
    Path(path).write_text("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
                          f"<title>snapbench demo</title><style>{style}</style></head><body>"
                          + "\n".join(p for p in parts if p) + "</body></html>",
                          encoding="utf-8")
