"""The one global calibration of the shell model: p_max/G at the four published geometries for
several walls (h_w, t_w), 4 elements across, inflation to p_max only. The chosen pair is the
default of ``design.geometry.Geometry``; docs/shell-model.md shows the table.

    ./dev bench calibrate_wall [h_w/r_o:t_w/r_o ...]
"""

from __future__ import annotations

import sys
import warnings

from snapbench.design.geometry import Geometry
from snapbench.design.shell import ShellModel, simulate, thresholds

warnings.filterwarnings("ignore", module="felupe")
PUBLISHED = [(46.0, 0.144, 0.0507), (37.8, 0.118, 0.024), (39.7, 0.066, 0.0090),
             (50.5, 0.111, 0.0356)]
WALLS = ["0.05:0.24", "0.05:0.30", "0.10:0.28", "0.12:0.24", "0.12:0.30", "0.15:0.36"]


def main() -> None:
    walls = sys.argv[1:] or WALLS
    print("| h_w/r_o, t_w/r_o | " + " | ".join(f"({t}°, {s})" for t, s, _ in PUBLISHED) + " |")
    print("|---|" + "---|" * len(PUBLISHED))
    for w in walls:
        hw, tw = (float(x) for x in w.split(":"))
        cells = []
        for th, ts, pub in PUBLISHED:
            g = Geometry(th, ts * 10, hw_over_ro=hw, tw_over_ro=tw)
            pm = thresholds(simulate(ShellModel(g, n_thick=4), until="pmax"))["p_max_over_g"]
            cells.append(f"{(pm - pub) / pub * 100:+.1f} %")
        print(f"| {hw}, {tw} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
