"""A figure's own layout, as drawn: every text's size on the page and every clash.

:func:`problems` draws a matplotlib figure and records each text the renderer actually draws
(ticks outside the view, empty labels and hidden artists are not drawn, so not counted), then
judges it as the report page shows it: an image wider than the page is scaled down to the
page's width, and its text with it.
"""

from __future__ import annotations

import itertools


def drawn_texts(fig) -> list:
    """(text artist, window bbox) of every non-empty text drawn, in drawing order."""
    if not hasattr(fig.canvas, "get_renderer"):  # closed by pyplot: draw it with Agg again
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        FigureCanvasAgg(fig)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    seen = []
    original = type(renderer).draw_text

    def record(self, gc, x, y, s, prop, angle, ismath=False, mtext=None):
        if mtext is not None and str(s).strip():
            seen.append(mtext)
        return original(self, gc, x, y, s, prop, angle, ismath=ismath, mtext=mtext)

    type(renderer).draw_text = record
    try:
        fig.canvas.draw()
    finally:
        type(renderer).draw_text = original
    renderer = fig.canvas.get_renderer()
    out, ids = [], set()
    for t in seen:
        if id(t) not in ids:
            ids.add(id(t))
            out.append((t, t.get_window_extent(renderer)))
    return out


def _overlap(a, b, slack: float = 0.5) -> bool:
    return (min(a.x1, b.x1) - max(a.x0, b.x0) > slack
            and min(a.y1, b.y1) - max(a.y0, b.y0) > slack)


def problems(fig, *, page_px: float = 1100.0, min_px: float = 9.0) -> list[str]:
    """What a reader would struggle with: text smaller than ``min_px`` on a page ``page_px``
    wide, two texts drawn over each other, and axes (insets included) over other axes."""
    scale = min(1.0, page_px / (fig.get_figwidth() * fig.dpi))
    texts = drawn_texts(fig)
    out = []
    for t, _ in texts:
        px = t.get_fontsize() * fig.dpi / 72.0 * scale
        if px < min_px - 1e-9:
            out.append(f"text {t.get_text()!r} is {px:.1f} px on the page (< {min_px:g})")
    for (ta, a), (tb, b) in itertools.combinations(texts, 2):
        if _overlap(a, b):
            out.append(f"texts {ta.get_text()!r} and {tb.get_text()!r} overlap")
    renderer = fig.canvas.get_renderer()
    axes = [ax for ax in fig.get_axes() if ax.get_visible()]
    for a, b in itertools.combinations(axes, 2):
        if a.get_shared_x_axes().joined(a, b) and a.bbox.bounds == b.bbox.bounds:
            continue  # a twin: the same box on purpose
        if a.bbox.bounds == b.bbox.bounds:
            continue
        if _overlap(a.get_window_extent(renderer), b.get_window_extent(renderer), slack=1.0):
            out.append(f"axes {a.get_title() or a.get_label()!r} and "
                       f"{b.get_title() or b.get_label()!r} overlap")
    return out
