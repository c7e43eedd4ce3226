"""Issue #9, part 3: an independent 3D check of the deflation stroke at (46 deg, 0.144).

felupe's own 3D continuum (design/shell/solid3d.py: the cross-section revolved into
triquadratic hexahedra, half the circle, the cap shift of S4.2, volume control) is put on the
axisymmetric model's deflation stroke and traced down through the pressure minimum, beside
the axisymmetric model on the same cross-section. At this point the axisymmetric stroke
loses no Fourier mode before its minimum (bench_shell_admissible), so the coupled model of
part 2 follows the axisymmetric path there: this is the stroke it would trace.

1. The axisymmetric cycle (n_thick = 4, the paper's four elements across; S4.3).
2. The 3D start: the first deflation state after deflation's first snap (the cap's, at
   V/r_o^3 = 1.98), revolved; equilibrium of the perfect 3D shell there (consistency: the
   same pressure), then the cap shift raised to eps_s in increments of 1e-4 at fixed volume.
3. Volume-controlled deflation in steps of 0.02 r_o^3 until the pressure has passed its
   minimum: p/G against the axisymmetric model at the same volume, and how far from
   axisymmetric the shell is (largest spread around a ring, mm).

Before that, in seconds, the consistency of the 3D model on a coarse cross-section (2
across): its cavity volume against the axisymmetric model's, the ripple of the perfect
shell around the ring, and the coupled model's forces at a random non-axisymmetric state
against it as the cells around narrow (tests/test_solid3d.py asserts these).

It takes 30-60 min (each Newton iteration factorises the 3D system, 18-27 k dofs).

    ./dev bench bench_shell_3d [--n-phi 8] [--eps 1e-3] [--eps 2e-3] [--consistency-only]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
import numpy as np

from snapbench.design.shell.study import shell_pool

THETA, TS_RATIO, RO = 46.0, 0.144, 10.0
PAPER_P_MIN = 0.0163  # p_min/G of the paper's 3D model: 4.28 kPa at G = 262 kPa (main text)
DV = 0.02  # volume step, r_o^3


def axisymmetric():
    warnings.filterwarnings("ignore", module="felupe")
    from snapbench.design.shell.geometry import Geometry
    from snapbench.design.shell.model import ShellModel, simulate, thresholds

    g = Geometry(THETA, TS_RATIO * RO, ro_mm=RO)
    c = simulate(ShellModel(g, n_thick=4), keep_states=True)
    return c, thresholds(c)


def consistency():
    warnings.filterwarnings("ignore", module="felupe")
    from snapbench.design.shell._coupled import CoupledModel
    from snapbench.design.shell.geometry import Geometry
    from snapbench.design.shell.model import simulate
    from snapbench.design.shell.solid3d import Solid3D, against_coupled, equilibrium

    g = Geometry(THETA, TS_RATIO * RO, ro_mm=RO)
    print("consistency, 2 across (as tests/test_solid3d.py):")
    for n_phi in (4, 8, 12):
        S = Solid3D(g, n_thick=2, n_phi=n_phi, eps_s=0.0)
        v_axi = S.axi.volume(np.zeros(S.axi.n))
        print(f"  {n_phi:2d} cells around ({180 / n_phi:.1f} deg): stress-free cavity volume "
              f"{S.v0 / v_axi - 1:+.1e} off the axisymmetric model's")
    c = simulate(S.axi, until="pmax", keep_states=True)
    k = len(c.infl["p"]) // 2
    u_axi, p = c.states["infl"][k], float(c.infl["p"][k])
    S = Solid3D(g, n_thick=2, n_phi=8, eps_s=0.0)
    U = S.from_axisymmetric(u_axi)
    x, p3, _ = equilibrium(S, U.ravel(), p, S.volume(U))
    print(f"  8 around, the revolved inflation equilibrium at p/G {p:.5f}: 3D equilibrium "
          f"{(p3 / p - 1) * 100:+.3f} %, ripple around the ring "
          f"{S.asymmetry(x.reshape(-1, 3)) / RO:.1e} r_o")
    for harmonic in (1, 3):
        C = CoupledModel(S.axi, (0, harmonic))
        rng = np.random.default_rng(harmonic)
        y = C.embed(u_axi.ravel()[S.axi.dof1])
        y[S.axi.n:] = 0.002 * RO * rng.standard_normal(C.n - S.axi.n)
        w = rng.standard_normal(C.n)
        e = {n_phi: against_coupled(Solid3D(g, n_thick=2, n_phi=n_phi, eps_s=0.0), C, y, w, p)
             for n_phi in (12, 24, 48)}
        for n_phi, (f, ld, v) in e.items():
            print(f"  harmonics 0, {harmonic}, {n_phi} around ({180 / n_phi:.2f} deg): force "
                  f"{f * 100:+.3f} %, load {ld:+.1e}, volume {v:+.1e}")
        f1, f2 = e[24][0], e[48][0]
        print(f"  harmonics 0, {harmonic}: force ratio 24/48 {f1 / f2:.2f}, Richardson "
              f"{(4 * f2 - f1) / 3:+.1e}")


def run3d(args):
    n_phi, eps, c = args
    warnings.filterwarnings("ignore", module="felupe")
    from snapbench.design.shell.geometry import Geometry
    from snapbench.design.shell.model import SolverError
    from snapbench.design.shell.solid3d import Solid3D, equilibrium, impose, trace

    t0 = time.perf_counter()
    ro3 = RO ** 3
    d = c.defl
    first_snap = c.snaps["defl"][0] if c.snaps["defl"] else None
    # the snap's landing: the snap moves the volume on by 0.02 r_o^3 (model.simulate); the
    # states just before it crowd at the fold
    i0 = 0 if first_snap is None else int(np.flatnonzero(d["v"] < first_snap - 0.01 * ro3)[0])
    S = Solid3D(Geometry(THETA, TS_RATIO * RO, ro_mm=RO), n_thick=4, n_phi=n_phi, eps_s=0.0)
    U = S.from_axisymmetric(c.states["defl"][i0])
    got = equilibrium(S, U.ravel(), float(d["p"][i0]), S.volume(U))
    if got is None:
        return dict(n_phi=n_phi, eps=eps, error="no 3D equilibrium at the start")
    x, p_perfect, _ = got
    try:  # increments of 1e-4 r_o: 1.25e-4 at once did not converge (one-off, 12 around)
        U, p, n_imp = impose(S, x.reshape(-1, 3), p_perfect, eps, steps=round(eps / 1e-4))
    except SolverError as e:
        return dict(n_phi=n_phi, eps=eps, error=str(e))

    def progress(row):  # one line a step on stderr: the run takes half an hour
        print(f"eps_s {eps:g}: V/r_o^3 {row[0] / ro3:.4f} p/G {row[1]:.5f} "
              f"({(time.perf_counter() - t0) / 60:.1f} min)", file=sys.stderr, flush=True)

    try:
        tr = trace(S, U, p, -DV * ro3, v_end=float(d["v"][i0]) - 1.5 * ro3, progress=progress)
    except SolverError as e:
        return dict(n_phi=n_phi, eps=eps, error=str(e))
    return dict(n_phi=n_phi, eps=eps, dofs=S.n, i0=i0, v_start=float(d["v"][i0]) / ro3,
                p_axi_start=float(d["p"][i0]), p_perfect=p_perfect, p_imposed=p,
                newton_impose=n_imp, v=tr.v / ro3, p=tr.p, asym=tr.asym, apex_x=tr.apex_x,
                end=tr.end, newton=tr.newton, seconds=time.perf_counter() - t0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-phi", type=int, default=8, help="hexahedra around the half circle")
    ap.add_argument("--eps", type=float, action="append",
                    help="cap shift / r_o (repeatable; default 1e-3 and 2e-3)")
    ap.add_argument("--consistency-only", action="store_true",
                    help="only the consistency checks (seconds)")
    a = ap.parse_args()
    eps_list = a.eps or [1e-3, 2e-3]
    t0 = time.perf_counter()
    consistency()
    if a.consistency_only:
        return
    c, t = axisymmetric()
    print(f"(46 deg, 0.144), n_thick = 4: axisymmetric cycle in {c.seconds:.0f} s; "
          f"p_max/G {t['p_max_over_g']:.4f}, p_min/G {t['p_min_over_g']:.4f} "
          f"(paper {PAPER_P_MIN}) at V/r_o^3 {t['v_pmin_over_ro3']:.3f}", flush=True)
    with shell_pool(min(2, len(eps_list))) as pool:
        runs = list(pool.map(run3d, [(a.n_phi, e, c) for e in eps_list]))
    dv, dp = c.defl["v"] / RO ** 3, c.defl["p"]
    for r in runs:
        if "error" in r:
            print(f"eps_s {r['eps']:g}: {r['error']}")
            continue
        print(f"\n3D, {r['n_phi']} hexahedra around the half circle ({r['dofs']} dofs), "
              f"cap shift eps_s = {r['eps']:g} r_o; {r['seconds'] / 60:.1f} min, "
              f"{r['newton_impose']} + {r['newton']} Newton iterations")
        print(f"start: deflation state {r['i0']} at V/r_o^3 = {r['v_start']:.4f}: axisymmetric "
              f"p/G {r['p_axi_start']:.6f}, 3D perfect {r['p_perfect']:.6f} "
              f"({(r['p_perfect'] / r['p_axi_start'] - 1) * 100:+.3f} %), with the shift "
              f"{r['p_imposed']:.6f}")
        print(f"{'V/r_o^3':>8} {'p/G 3D':>9} {'p/G axi':>9} {'diff':>9} {'asym mm':>8} "
              f"{'apex x mm':>9}")
        for v, p, s, ax in zip(r["v"], r["p"], r["asym"], r["apex_x"]):
            pa = float(np.interp(-v, -dv, dp))
            print(f"{v:8.4f} {p:9.5f} {pa:9.5f} {p - pa:+9.5f} {s:8.4f} {ax:+9.4f}")
        k = int(np.argmin(r["p"]))
        print(f"end: {r['end']}; 3D p_min/G {r['p'][k]:.4f} at V/r_o^3 {r['v'][k]:.3f} "
              f"(axisymmetric {t['p_min_over_g']:.4f}, paper {PAPER_P_MIN})")
    ok = [r for r in runs if "error" not in r]
    if len(ok) == 2:
        m = [float(np.min(r["p"])) for r in ok]
        print(f"\ndoubling eps_s moves the 3D p_min by {abs(m[1] - m[0]):.5f} G = "
              f"{abs(m[1] - m[0]) / t['p_max_over_g'] * 100:.2f} % of p_max")
    print(f"\ntotal {(time.perf_counter() - t0) / 60:.1f} min")


if __name__ == "__main__":
    main()
