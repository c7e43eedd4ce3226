"""Parameter study (S6.1): the shell model over a (theta_s, t_s/r_o) grid, cached and resumable.

Each point is cached as one JSON file named by a hash of its parameters, the mesh and the model
version, so an interrupted study resumes where it stopped and a changed model recomputes. Points
run on a local process pool, or on a dask.distributed cluster when a scheduler address is given.
A point that fails is kept with its reason (and counted), never dropped silently.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .geometry import DEFAULT_MESH
from ...errors import InputError

DEFAULT_GRID = {"theta_deg": (20.0, 55.0, 2.5), "ts_over_ro": (0.05, 0.20, 0.01)}


class StudyError(InputError):
    pass


@dataclass(frozen=True)
class Point:
    theta_deg: float
    ts_over_ro: float
    mesh: int = DEFAULT_MESH

    def key(self) -> str:
        from .model import MODEL_VERSION, MODES_3D

        text = json.dumps({"theta": round(self.theta_deg, 6), "ts": round(self.ts_over_ro, 6),
                           "mesh": self.mesh, "model": MODEL_VERSION, "modes": MODES_3D},
                          sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def axis(spec) -> np.ndarray:
    """(start, stop, step) inclusive, or a 'a:b:step' string."""
    if isinstance(spec, str):
        try:
            spec = tuple(float(x) for x in spec.split(":"))
        except ValueError:
            raise StudyError(f"grid axis {spec!r}: write start:stop:step, e.g. 20:55:2.5") from None
    if len(spec) != 3 or spec[2] <= 0 or spec[1] < spec[0]:
        raise StudyError(f"grid axis {spec!r}: need start <= stop and a positive step")
    a, b, s = spec
    return np.round(np.arange(a, b + 0.5 * s, s), 6)


def grid_points(theta=DEFAULT_GRID["theta_deg"], ts=DEFAULT_GRID["ts_over_ro"],
                mesh: int = DEFAULT_MESH):
    return [Point(float(t), float(r), mesh) for t in axis(theta) for r in axis(ts)]


def curve_record(curve) -> dict:
    """What :func:`thresholds` needs of a curve, as JSON (the cache keeps it, so that the
    thresholds can be recomputed without simulating again)."""
    keys = ("p", "v", "y", "u", "fold")
    return {"infl": {k: np.round(curve.infl[k], 10).tolist() for k in keys if k in curve.infl},
            "defl": {k: np.round(curve.defl[k], 10).tolist() for k in keys if k in curve.defl},
            "v_snap_infl": curve.v_snap_infl, "v_snap_defl": curve.v_snap_defl,
            "dy_snap": curve.dy_snap, "v0": curve.v0, "asym": curve.asym,
            "modes": list(curve.modes), "strain_max": curve.strain_max}


def rethreshold(result: dict) -> dict:
    """A cached result with its thresholds recomputed from its stored curve."""
    from .geometry import Geometry
    from .model import Curve, Material, thresholds

    c = result.get("curve")
    if result.get("status") != "ok" or not c or "u" not in c["infl"]:
        return result
    curve = Curve(Geometry(result["theta_deg"], result["ts_over_ro"] * 10.0), Material(),
                  {k: np.asarray(v) for k, v in c["infl"].items()},
                  {k: np.asarray(v) for k, v in c["defl"].items()}, c["v0"], c["v_snap_infl"],
                  c["v_snap_defl"], result.get("closure_error", float("nan")), 0.0, 0, 0,
                  dy_snap=c["dy_snap"], asym={k: tuple(v) for k, v in c.get("asym", {}).items()},
                  modes=tuple(c.get("modes", ())), strain_max=c.get("strain_max", 0.0))
    return {**result, **thresholds(curve)}


def single_threaded() -> None:
    """Run the shell model's cell kernel on one numba thread in this process: a pool's
    initializer (or dask's ``client.run``), since the pool's processes already fill the cores
    and threads on top of them would only contend."""
    import numba

    numba.set_num_threads(1)


def shell_pool(workers: int):
    """A process pool for shell-model runs. Its workers are spawned, not forked: once this
    process has run the cell kernel, its OpenMP threads make fork() unsafe (GNU OpenMP aborts
    the child). Each worker runs the kernel on one thread (:func:`single_threaded`)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(max_workers=workers, initializer=single_threaded,
                               mp_context=multiprocessing.get_context("spawn"))


def run_point(point: Point) -> dict:
    """Simulate one grid point (in a worker); the result or the stated reason of failure."""
    import warnings

    warnings.filterwarnings("ignore", module="felupe")
    from .geometry import Geometry
    from .model import MODEL_VERSION, MODES_3D, ShellModel, initial_slope, simulate, thresholds

    t0 = time.perf_counter()
    out = {"theta_deg": point.theta_deg, "ts_over_ro": point.ts_over_ro, "mesh": point.mesh,
           "model": MODEL_VERSION}
    try:
        geom = Geometry(point.theta_deg, point.ts_over_ro * 10.0)
        model = ShellModel(geom, n_thick=point.mesh)
        out["dpdv0_ro3_over_g"] = initial_slope(model)
        curve = simulate(model, modes=MODES_3D)
        out.update(thresholds(curve))
        out["closure_error"] = curve.closure_error
        out["notes"] = curve.notes
        out["curve"] = curve_record(curve)
        out["status"] = "ok"
    except Exception as e:  # bad geometry, solver failure, or a bug: keep the point, say why
        out.update(status="failed", reason=f"{type(e).__name__}: {e}")
    out["seconds"] = round(time.perf_counter() - t0, 2)
    return out


def run_study(points, cache_dir: str | Path, *, workers: int = 2, scheduler: str | None = None,
              progress: bool = True, retry_failed: bool = True) -> list[dict]:
    """Results of every point, computing only those not in the cache (and, with
    ``retry_failed``, those cached as failed: a failure may have been a bug since fixed)."""
    cache = Path(cache_dir)
    cache.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict] = {}
    todo = []
    for p in points:
        f = cache / f"{p.key()}.json"
        if f.exists():
            try:
                cached = json.loads(f.read_text())
                if cached.get("status") == "ok" or not retry_failed:
                    # thresholds from the current code: their definitions may have changed
                    results[p.key()] = rethreshold(cached)
                    continue
            except json.JSONDecodeError:
                pass  # a file cut short by a crash: compute it again
        todo.append(p)
    from tqdm import tqdm

    bar = tqdm(total=len(points), initial=len(points) - len(todo), unit="point",
               desc="study", disable=not progress)

    def store(p, r):
        tmp = cache / f"{p.key()}.json.tmp"
        tmp.write_text(json.dumps(r))
        os.replace(tmp, cache / f"{p.key()}.json")  # atomic: a kill never leaves half a file
        results[p.key()] = r
        bar.update(1)
        bar.set_postfix(failed=sum(x["status"] != "ok" for x in results.values()))

    if todo and scheduler:
        try:
            from dask.distributed import Client, as_completed
        except ImportError:
            raise StudyError("--scheduler needs dask.distributed: pip install 'dask[distributed]'"
                             ) from None
        client = Client(scheduler)
        client.run(single_threaded)
        futures = {client.submit(run_point, p, pure=False): p for p in todo}
        for fut in as_completed(futures):
            store(futures[fut], fut.result())
        client.close()
    elif todo and workers > 1:
        from concurrent.futures import as_completed

        with shell_pool(workers) as pool:
            futures = {pool.submit(run_point, p): p for p in todo}
            for fut in as_completed(futures):
                store(futures[fut], fut.result())
    else:
        for p in todo:
            store(p, run_point(p))
    bar.close()
    return [results[p.key()] for p in points]


def add_initial_slopes(path: str | Path) -> int:
    """Give every point of a study dataset that lacks it the model's initial slope
    (:func:`.model.initial_slope`, one linear solve at the point's geometry and mesh), in
    place; returns how many were added. For datasets computed before the slope was part of
    every point; the thresholds are not touched."""
    import warnings

    from .geometry import Geometry
    from .model import ShellModel, initial_slope

    warnings.filterwarnings("ignore", module="felupe")
    path = Path(path)
    data = json.loads(path.read_text())
    added = 0
    for pt in data["points"]:
        if pt.get("status") != "ok" or pt.get("dpdv0_ro3_over_g") is not None:
            continue
        model = ShellModel(Geometry(pt["theta_deg"], pt["ts_over_ro"] * 10.0),
                           n_thick=int(pt.get("mesh", DEFAULT_MESH)))
        pt["dpdv0_ro3_over_g"] = initial_slope(model)
        added += 1
    if added:
        data["provenance"]["initial_slope"] = ("added by design/shell/study.py "
                                               "add_initial_slopes (the model's stress-free "
                                               "tangent, one linear solve a point)")
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(data, indent=0))
        os.replace(tmp, path)
    return added


def write_dataset(results: list[dict], path: str | Path, provenance: dict) -> None:
    """The study as one JSON file: provenance and every point's thresholds (the curves stay
    in the cache: the dataset ships in the repository and the chart needs the numbers only)."""
    points = [{k: v for k, v in r.items() if k != "curve"} for r in results]
    Path(path).write_text(json.dumps({"provenance": provenance, "points": points}, indent=0))


def import_simulations(paths) -> list[dict]:
    """A study from a lab's own simulation files (the JSON shape of #4's importer, e.g. the
    authors' Abaqus scripts or ``design simulate --out``): one point per file, thresholds by
    the S5 analysis. Each file's ``params`` must give theta_deg and ts_over_ro (or ts_mm with
    ro_mm), and g_kpa for the normalisation; ro_mm defaults to 10."""
    from ...analysis.importers import ImportError_, read_simulation_json
    from ...analysis.thresholds import AnalysisError, analyze

    out = []
    for path in paths:
        row = {"source": str(path), "model": "imported"}
        try:
            rec = read_simulation_json(path)
            prm = rec["params"]
            ro = float(prm.get("ro_mm", 10.0))
            ts = (float(prm["ts_over_ro"]) if "ts_over_ro" in prm
                  else float(prm["ts_mm"]) / ro if "ts_mm" in prm else None)
            if "theta_deg" not in prm or ts is None or "g_kpa" not in prm:
                raise StudyError(f"{path}: params need theta_deg, ts_over_ro (or ts_mm) and "
                                 f"g_kpa; found {sorted(prm)}")
            g = float(prm["g_kpa"])
            row.update(theta_deg=float(prm["theta_deg"]), ts_over_ro=float(ts))
            r = analyze(rec["volume_ul"], rec["p_kpa"], y=rec.get("y"), allie=rec.get("allie"),
                        allvd=rec.get("allvd"), events=True)
            iso = r.get("isochoric") or {}

            def norm(x, scale):
                return None if x is None else x / scale

            row.update(
                p_max_over_g=norm(r.get("p_max_kpa"), g), p_min_over_g=norm(r.get("p_min_kpa"), g),
                v_max_over_ro3=norm(iso.get("v_inflation_ul"), ro ** 3),
                v_min_over_ro3=norm(iso.get("v_deflation_ul"), ro ** 3),
                status="ok")
            cyc = (r.get("cycles") or [{}])[0]
            if cyc.get("dy_pmax_mm") is not None:
                row["stroke_pmax_over_ro"] = cyc["dy_pmax_mm"] / ro
        except (ImportError_, AnalysisError, StudyError, KeyError, TypeError, ValueError) as e:
            row.update(status="failed", reason=f"{type(e).__name__}: {e}")
        out.append(row)
    return out
