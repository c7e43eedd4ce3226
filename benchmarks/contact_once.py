"""One cycle with the experimental self-contact (ShellModel(contact=True)): python benchmarks/contact_once.py THETA TS_OVER_RO."""
import sys, warnings, time, numpy as np
warnings.filterwarnings("ignore")
from snapbench.design.shell.geometry import Geometry
from snapbench.design.shell.model import ShellModel, simulate, thresholds
th, ts = float(sys.argv[1]), float(sys.argv[2])
m = ShellModel(Geometry(th, ts*10), contact=True)
t = time.time()
try:
    c = simulate(m, keep_states=True)
except Exception as e:
    print("FAILED", type(e).__name__, e, time.time()-t); raise SystemExit
r = thresholds(c)
print(f"({th}, {ts}) contact: p_max/G {r['p_max_over_g']:.4f} p_min/G {r['p_min_over_g']} strain {c.strain_max:.3f} "
      f"folded infl {c.infl['fold'].max()} defl {c.defl['fold'].max()} closure {c.closure_error:.1e} {time.time()-t:.0f} s steps {c.steps} newton {c.newton}")
print(c.notes[:6])
from pathlib import Path
from snapbench.design.figures import plot_shapes
plot_shapes(m, c, Path(f"/tmp/shapes-contact-{th:g}-{ts:g}.png"))
np.savez(f"/tmp/contact-{th:g}-{ts:g}.npz", vi=c.infl["v"], pi=c.infl["p"], vd=c.defl["v"], pd=c.defl["p"])
