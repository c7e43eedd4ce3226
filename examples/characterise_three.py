"""Characterise three simulated actuators (S3.2) and compare their PV curves on one plot.

    python examples/characterise_three.py [FOLDER]

Writes FOLDER/A.h5, B.h5, C.h5 and FOLDER/three.png (default: the current folder).
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # a script; in a notebook leave the backend alone
import matplotlib.pyplot as plt

import snapbench as sb

folder = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
actuators = {"A": "pmax=9kPa pmin=3kPa", "B": "pmax=13.3kPa pmin=4.3kPa",
             "C": "pmax=18kPa pmin=6kPa"}
fig, ax = plt.subplots(figsize=(7, 4.5))
for name, truth in actuators.items():
    with sb.Bench("sim", sim_actuator=truth) as bench:
        res = bench.run("pv", folder / f"{name}.h5", cycles=2, actuator=f"id={name}")
    m = sb.read_run(res.path).measurement()
    ax.plot(m["volume_ul"], m["p_kpa"], lw=0.8,
            label=f"{name}: p_max {res.analysis['p_max_kpa']:.2f} kPa, "
                  f"p_min {res.analysis['p_min_kpa']:.2f} kPa")
ax.set(xlabel="volume ΔV (µL)", ylabel="pressure p (kPa)")
ax.legend()
fig.savefig(folder / "three.png", dpi=120)
print(f"wrote {folder / 'three.png'}")
