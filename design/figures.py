"""Figures that are read by looking: the Fig. S24 heat maps of the sequence statistics."""

from __future__ import annotations

import math
from pathlib import Path


def plot_s24(cells: list[dict], path: str | Path) -> None:
    """Three panels like Fig. S24: alpha, log10 mu and log10 eta over (n, h). PNG or SVG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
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
