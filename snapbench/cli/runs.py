"""`snapbench runs`: run files as a collection: a catalog to find them by, and rewriting old
ones for every HDF5 reader."""

from __future__ import annotations

import json

import click

from .common import CATALOG, BadInput, JSON, cli


@cli.group(short_help="Run files as a collection: a catalog, and old files rewritten.")
def runs() -> None:
    """Run files as a collection: `index` them into a catalog, `list` them by what they
    hold, `rewrite` old ones for every HDF5 reader."""


@runs.command("index", short_help="Index run files into the catalog.")
@click.argument("folders", nargs=-1, required=True, type=click.Path())
@CATALOG
def runs_index(folders, catalog):
    """Read every run file under FOLDERS (recursively; files may be named too) into the
    catalog: protocol, status, the actuator and operator, when, the thresholds of its
    analysis. Idempotent: an unchanged file is not read again, a changed one is, a damaged one
    is listed as damaged, one still being written (or crashed) as unfinished, and the rows of
    files gone from a folder are dropped. The catalog is only an index: deleting it loses
    nothing the run files do not hold. Crash images, originals kept by `runs rewrite` and
    half-written copies beside a run file are not runs of their own and are skipped."""
    from ..records.catalog import CatalogError, connect, index

    try:
        con = connect(catalog)
        try:
            rep = index(con, folders)
        finally:
            con.close()
    except CatalogError as e:
        raise BadInput(str(e)) from None
    click.echo(f"{rep.seen} run files: {rep.read} read, {rep.unchanged} unchanged, "
               f"{rep.damaged} damaged, {rep.unfinished} unfinished"
               + (f", {rep.removed} gone and dropped" if rep.removed else "")
               + f" -> {catalog}")


@runs.command("list", short_help="List the catalog's runs, optionally filtered.")
@click.option("--where", default=None,
              help='A filter, e.g. "material = pdms and theta > 40" (fields: protocol, status, '
                   "state, id, theta, ts, ro, ri, ts_ro, material, g, batch, operator, p_max, "
                   "p_min, cycles, date, path; = != < <= > >= and ~ (contains); and, or, "
                   "parentheses).")
@CATALOG
@JSON
def runs_list(where, catalog, as_json):
    """The runs in the catalog: protocol, actuator, status, date and the thresholds of each
    one's analysis (kPa). With --json, every column of every row (docs/run-format.md,
    Catalog)."""
    from pathlib import Path

    from ..records.catalog import CatalogError, connect, select

    if not Path(catalog).exists():
        raise BadInput(f"--catalog {catalog}: no such catalog: `snapbench runs index FOLDER` "
                       "builds it")
    try:
        con = connect(catalog)
        try:
            rows = select(con, where)
        finally:
            con.close()
    except CatalogError as e:
        raise BadInput(str(e)) from None
    if as_json:
        for r in rows:
            r["tags"] = json.loads(r["tags"]) if r.get("tags") else {}
            r["actuator"] = json.loads(r["actuator"]) if r.get("actuator") else None
        click.echo(json.dumps(rows))
        return
    if not rows:
        click.echo("no runs" + (" match" if where else " in the catalog"))
        return

    def num(x, nd=2):
        return "" if x is None else f"{x:.{nd}f}"

    table = [("date", "protocol", "status", "actuator", "geometry", "p_max kPa", "p_min kPa",
              "file")]
    for r in rows:
        status = r["status"] or r["state"]
        if r["state"] != "ok":
            status = r["state"] + (f" ({r['status']})" if r["status"] else "")
        geom = " ".join(x for x in (
            f"{r['theta']:g}°" if r["theta"] is not None else "",
            f"t_s {r['ts_mm']:g}" if r["ts_mm"] is not None else "",
            f"r_o {r['ro_mm']:g}" if r["ro_mm"] is not None else "", r["material"] or "",
            f"batch {r['batch']}" if r["batch"] else "") if x)
        table.append(((r["start_time"] or "")[:16].replace("T", " "), r["protocol"] or "",
                      status, r["actuator_id"] or "", geom, num(r["p_max_kpa"]),
                      num(r["p_min_kpa"]), r["path"]))
    widths = [max(len(str(row[i])) for row in table) for i in range(len(table[0]))]
    for row in table:
        click.echo("  ".join(str(c).ljust(w) for c, w in zip(row, widths)).rstrip())


@runs.command("rewrite", short_help="Rewrite run files so that HDF5 1.10 readers open them.")
@click.argument("paths", nargs=-1, required=True, type=click.Path(dir_okay=False))
def runs_rewrite(paths):
    """Rewrite each closed run file in place in the format every HDF5 reader opens (HDF5 1.10
    and later: Debian's h5dump, MATLAB, HDFView, older h5py). snapbench before this release
    wrote with the newest encodings of the HDF5 its h5py bundled, which 1.10 cannot read.
    Every row, seal and attribute is kept as stored; the original stays beside it as
    RUN.orig.h5. A run still being written, or crashed, is refused: its resume rewrites it."""
    from ..records.runfile import RunFileError, rewrite

    for path in paths:
        try:
            keep = rewrite(path)
        except RunFileError as e:
            raise BadInput(str(e)) from None
        click.echo(f"{path}: rewritten for HDF5 1.10 and later (the original: {keep})")
