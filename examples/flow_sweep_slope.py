"""A flow-rate sweep (S3.2, Fig. S6) on the simulated rig, and how the thresholds move with
the rate: the weighted slope with its standard error.

    python examples/flow_sweep_slope.py [FOLDER]
"""

import sys
from pathlib import Path

import snapbench as sb

folder = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
with sb.Bench("sim", sim_actuator="pmax=13.3kPa pmin=4.3kPa") as bench:
    res = bench.run("sweep", folder / "sweep.h5", rates_ul_s=(20, 50, 80), cycles=2)
a = res.analysis
for row in a["flows"]:
    print(f"{row['rate_ul_s']:5.0f} uL/s: p_max {row['p_max_kpa']:.3f} kPa, "
          f"p_min {row['p_min_kpa']:.3f} kPa")
for q in ("p_max", "p_min"):
    b, se = a[f"slope_{q}_kpa_per_ul_s"]
    print(f"d{q}/dQ = {1000 * b:+.2f} ± {1000 * se:.2f} Pa per µL/s")
