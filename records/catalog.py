"""The run catalog: an index of run files in one SQLite file (the standard library's sqlite3).

Every row says what one run file holds: its protocol and status, the actuator it was made on
(the run file's ``actuator`` record, docs/run-format.md), the operator, when, and the
thresholds of its analysis. The catalog is only an index: every value in it is read from a
run file, so deleting it loses nothing, and :func:`index` builds it again. Keep it on a local
disk: SQLite's locking is unreliable on network shares (NFS, SMB), and a catalog two
processes write at once there can be corrupted.

Indexing is idempotent: a file whose size and modification time are those indexed is not
read again; a changed one is re-indexed; a damaged one is listed as ``damaged`` with why; one
still being written (or left by a crash) as ``unfinished``. Every read of a run file goes
through :func:`..records.runfile.read` (in a child process, with a time limit), so no file
can hang or crash an index run. Writes are short transactions that wait for each other
(``BEGIN IMMEDIATE`` and a busy timeout), so two runs finishing at once both land.

Queries (:func:`select`) take a small language, parsed here and turned into parameterised
SQL (no value is ever pasted into it): ``field op value`` terms joined by ``and`` and ``or``
(``and`` binds tighter), with parentheses; see :data:`FIELDS` and :data:`OPS`.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError, one_line
from .actuators import Actuator
from .runfile import RunFileError, read

SCHEMA_VERSION = 1
DEFAULT = "catalog.sqlite"
BUSY_TIMEOUT_S = 60.0
READERS = 4  # run files read at once while indexing (each in its own child process)
# derived copies beside a run file, not runs of their own
DERIVED = re.compile(r"\.(crashed(-\d+)?|orig(-\d+)?|rebasing|rewriting)\.h5$", re.I)
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"

COLUMNS = {  # column -> SQL type
    "path": "TEXT PRIMARY KEY", "size": "INTEGER", "mtime_ns": "INTEGER",
    "state": "TEXT NOT NULL", "status": "TEXT", "problem": "TEXT", "protocol": "TEXT",
    "start_time": "TEXT", "end_time": "TEXT", "actuator_id": "TEXT", "theta": "REAL",
    "ts_mm": "REAL", "ro_mm": "REAL", "ri_mm": "REAL", "ts_over_ro": "REAL",
    "material": "TEXT", "g_stated": "REAL", "batch": "TEXT", "operator": "TEXT",
    "tags": "TEXT", "p_max_kpa": "REAL", "p_min_kpa": "REAL", "p_max_std_kpa": "REAL",
    "p_min_std_kpa": "REAL", "cycles": "INTEGER", "slope_kpa_per_ul": "REAL",
    "slope_sd_kpa_per_ul": "REAL", "actuator": "TEXT", "indexed_at": "TEXT",
}

# the query language's fields: name -> (column or SQL expression, "num" or "text")
FIELDS = {
    "protocol": ("protocol", "text"), "status": ("status", "text"),
    "state": ("state", "text"), "id": ("actuator_id", "text"),
    "actuator": ("actuator_id", "text"), "theta": ("theta", "num"), "ts": ("ts_mm", "num"),
    "ro": ("ro_mm", "num"), "ri": ("ri_mm", "num"), "ts_ro": ("ts_over_ro", "num"),
    "material": ("material", "text"), "g": ("g_stated", "num"), "batch": ("batch", "text"),
    "operator": ("operator", "text"), "p_max": ("p_max_kpa", "num"),
    "p_min": ("p_min_kpa", "num"), "cycles": ("cycles", "num"),
    "date": ("substr(start_time, 1, 10)", "text"), "path": ("path", "text"),
}
OPS = {"=": "=", "==": "=", "!=": "!=", "<": "<", "<=": "<=", ">": ">", ">=": ">=",
       "~": "LIKE"}  # ~: contains


class CatalogError(InputError):
    pass


# --- the file ----------------------------------------------------------------------------


def connect(path: str | Path) -> sqlite3.Connection:
    """The catalog at ``path`` (created empty if it does not exist); CatalogError for a file
    that is not one of ours (or not SQLite at all)."""
    path = Path(path)
    if path.is_dir():
        raise CatalogError(f"--catalog {path}: is a folder; give a file such as {DEFAULT}")
    if not path.parent.exists():
        raise CatalogError(f"--catalog {path}: the folder {path.parent} does not exist")
    try:
        con = sqlite3.connect(str(path), timeout=BUSY_TIMEOUT_S, isolation_level=None)
        con.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000)}")
        con.execute("BEGIN IMMEDIATE")
        try:
            con.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
            row = con.execute("SELECT value FROM meta WHERE key = 'schema'").fetchone()
            if row is None:
                con.execute("INSERT INTO meta VALUES ('schema', ?)", (str(SCHEMA_VERSION),))
                cols = ", ".join(f"{k} {v}" for k, v in COLUMNS.items())
                con.execute(f"CREATE TABLE IF NOT EXISTS runs ({cols})")
            elif row[0] != str(SCHEMA_VERSION):
                raise CatalogError(f"{path}: a catalog of schema {row[0]}; this snapbench "
                                   f"writes {SCHEMA_VERSION}: delete it and `runs index` again "
                                   "(it is only an index of the run files)")
            con.execute("COMMIT")
        except BaseException:
            con.execute("ROLLBACK")
            raise
    except sqlite3.DatabaseError as e:
        raise CatalogError(f"{path}: not a snapbench catalog ({one_line(str(e))}); delete it "
                           "and `runs index` again (it is only an index)") from None
    return con


@contextlib.contextmanager
def _write(con: sqlite3.Connection):
    con.execute("BEGIN IMMEDIATE")
    try:
        yield con
        con.execute("COMMIT")
    except BaseException:
        con.execute("ROLLBACK")
        raise


# --- indexing ----------------------------------------------------------------------------


def _entry(path: Path) -> dict:
    """The catalog row of one run file, read (through runfile.read) as far as it can be."""
    st = path.stat()
    row = {k: None for k in COLUMNS}
    row.update(path=str(path), size=st.st_size, mtime_ns=st.st_mtime_ns,
               indexed_at=time.strftime("%Y-%m-%dT%H:%M:%S"))
    with open(path, "rb") as fh:
        head = fh.read(8)
    if head != HDF5_SIGNATURE:
        row.update(state="damaged", problem="not an HDF5 file (no HDF5 signature)")
        return row
    try:
        run = read(path)
    except RunFileError as e:
        row.update(state="damaged", problem=one_line(str(e), 300))
        return row
    a = run.attrs

    def attr_json(name):
        try:
            v = json.loads(a.get(name, "{}"))
        except ValueError:
            return {}
        return v if isinstance(v, dict) else {}

    meta = attr_json("actuator")
    act = Actuator.from_json(meta)
    row.update(status=run.status, protocol=str(a.get("protocol", "")) or None,
               start_time=str(a.get("start_time", "")) or None,
               end_time=run.end_time or None, actuator_id=act.id, theta=act.theta_s_deg,
               ts_mm=act.t_s_mm, ro_mm=act.r_o_mm, ri_mm=act.r_i_mm,
               ts_over_ro=act.ts_over_ro, material=act.material, g_stated=act.G_kpa,
               batch=act.batch, operator=str(a.get("operator", "unknown")),
               tags=json.dumps(act.tags), actuator=json.dumps(meta, default=str))
    res = run.analysis or {}
    if isinstance(res, dict):
        for k in ("p_max_kpa", "p_min_kpa", "p_max_std_kpa", "p_min_std_kpa"):
            v = res.get(k)
            row[k] = float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None
        cycles = res.get("cycles")
        row["cycles"] = len(cycles) if isinstance(cycles, list) else None
        slope = res.get("initial_slope") or {}
        if isinstance(slope, dict):
            for k, col in (("kpa_per_ul", "slope_kpa_per_ul"), ("sd_kpa_per_ul",
                                                               "slope_sd_kpa_per_ul")):
                v = slope.get(k)
                row[col] = float(v) if isinstance(v, (int, float)) else None
    if run.damage:
        row.update(state="damaged", problem=run.damage)
    elif not run.finished:
        from .runfile import LockFile

        live = LockFile(path).held_by_live_process()
        row.update(state="unfinished", problem=("still being written" if live else
                                                f"{run.status}: not finished"))
    else:
        row["state"] = "ok"
    return row


def _run_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*") if p.suffix.lower() in (".h5", ".hdf5")
                  and p.is_file() and not DERIVED.search(p.name))


@dataclass
class IndexReport:
    seen: int = 0
    read: int = 0  # new or changed, read afresh
    unchanged: int = 0
    removed: int = 0
    damaged: int = 0
    unfinished: int = 0


def index(con: sqlite3.Connection, targets, *, progress=None) -> IndexReport:
    """Index every run file under ``targets`` (folders, searched recursively, or files).
    Rows of files under a target folder that no longer exist are removed. ``progress(path)``
    is called for each file read."""
    rep = IndexReport()
    for target in targets:
        target = Path(target).resolve()
        if not target.exists():
            raise CatalogError(f"{target}: no such folder or run file")
        files = [target] if target.is_file() else _run_files(target)
        known = {r[0]: (r[1], r[2], r[3]) for r in con.execute(
            "SELECT path, size, mtime_ns, state FROM runs WHERE path = ? OR path LIKE ? "
            "ESCAPE '\\'", (str(target), _like_prefix(target)))}
        todo = []
        for path in files:
            rep.seen += 1
            st = path.stat()
            size, mtime, state = known.get(str(path), (None, None, None))
            # an unfinished run may finish, or be resumed, without a change we can see here
            if (size, mtime) == (st.st_size, st.st_mtime_ns) and state != "unfinished":
                rep.unchanged += 1
                _count(rep, state)
            else:
                todo.append(path)
        # each read runs in a child process of its own (runfile.read): a few at once
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(READERS) as pool:
            for path, row in zip(todo, pool.map(_entry, todo)):
                if progress is not None:
                    progress(path)
                rep.read += 1
                _count(rep, row["state"])
                put(con, row)
        if target.is_dir():
            gone = [p for p in known if not Path(p).exists()]
            with _write(con):
                for p in gone:
                    con.execute("DELETE FROM runs WHERE path = ?", (p,))
            rep.removed += len(gone)
    return rep


def _count(rep: IndexReport, state: str) -> None:
    if state == "damaged":
        rep.damaged += 1
    elif state == "unfinished":
        rep.unfinished += 1


def _like_prefix(folder: Path) -> str:
    text = str(folder).rstrip(os.sep) + os.sep
    return text.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_") + "%"


def put(con: sqlite3.Connection, row: dict) -> None:
    cols = list(COLUMNS)
    with _write(con):
        con.execute(f"INSERT OR REPLACE INTO runs ({', '.join(cols)}) VALUES "
                    f"({', '.join('?' for _ in cols)})", [row.get(c) for c in cols])


def index_file(catalog: str | Path, path: str | Path) -> dict:
    """Index one run file (a run that just ended); returns its row."""
    con = connect(catalog)
    try:
        row = _entry(Path(path).resolve())
        put(con, row)
        return row
    finally:
        con.close()


# --- queries -----------------------------------------------------------------------------

_TOKEN = re.compile(r"\s*(?:(\()|(\))|(!=|==|<=|>=|[=<>~])|'([^']*)'|\"([^\"]*)\"|([^\s()=<>!~'\"]+))")


def _tokens(text: str) -> list[tuple[str, str]]:
    out, i = [], 0
    text = text or ""
    while i < len(text):
        if text[i:].strip() == "":
            break
        m = _TOKEN.match(text, i)
        if not m or m.end() == i:
            raise CatalogError(f"--where {text!r}: cannot read it from {text[i:]!r} on")
        lp, rp, op, sq, dq, word = m.groups()
        if lp:
            out.append(("(", lp))
        elif rp:
            out.append((")", rp))
        elif op:
            out.append(("op", op))
        elif sq is not None or dq is not None:
            out.append(("str", sq if sq is not None else dq))
        else:
            low = word.lower()
            out.append(("and", low) if low == "and" else ("or", low) if low == "or"
                       else ("word", word))
        i = m.end()
    return out


def where_sql(text: str | None) -> tuple[str, list]:
    """``'material = pdms and theta > 40'`` -> ("(material = ?) AND (theta > ?)", ["pdms", 40.0]).

    Grammar: ``expr := conj ("or" conj)*``, ``conj := atom ("and" atom)*``,
    ``atom := "(" expr ")" | FIELD OP VALUE``, OP one of = != < <= > >= ~ (contains), a
    VALUE a number, a word or a quoted string. Fields: :data:`FIELDS`. CatalogError, one line
    naming what is wrong, for anything else."""
    if text is None or not text.strip():
        return "1", []
    toks = _tokens(text)
    params: list = []
    pos = 0

    def peek():
        return toks[pos] if pos < len(toks) else (None, None)

    def fail(why):
        raise CatalogError(f"--where {text!r}: {why} (e.g. \"material = pdms and theta > 40\"; "
                           f"fields {', '.join(FIELDS)})")

    def atom():
        nonlocal pos
        kind, val = peek()
        if kind == "(":
            pos += 1
            inner = expr()
            if peek()[0] != ")":
                fail("a '(' without its ')'")
            pos += 1
            return f"({inner})"
        if kind != "word":
            fail(f"expected a field, found {val!r}" if val else "expected a field at the end")
        name = val.lower()
        if name not in FIELDS:
            fail(f"unknown field {val!r}")
        pos += 1
        kind, op = peek()
        if kind != "op":
            fail(f"expected an operator after {val!r}")
        pos += 1
        kind, value = peek()
        if kind not in ("word", "str"):
            fail(f"expected a value after {val} {op}")
        pos += 1
        column, typ = FIELDS[name]
        if typ == "num":
            try:
                number = float(value)
            except ValueError:
                fail(f"{name} takes a number, not {value!r}")
            if op == "~":
                fail(f"~ (contains) is for text fields, not {name}")
            params.append(number)
        else:
            params.append(f"%{value}%" if op == "~" else value)
        sql_op = OPS[op]
        return f"{column} {sql_op} ?" + (" COLLATE NOCASE" if typ == "text" else "")

    def conj():
        nonlocal pos
        parts = [atom()]
        while peek()[0] == "and":
            pos += 1
            parts.append(atom())
        return " AND ".join(f"({p})" for p in parts)

    def expr():
        nonlocal pos
        parts = [conj()]
        while peek()[0] == "or":
            pos += 1
            parts.append(conj())
        return " OR ".join(f"({p})" for p in parts)

    sql = expr()
    if pos != len(toks):
        fail(f"unexpected {toks[pos][1]!r}")
    return sql, params


def select(con: sqlite3.Connection, where: str | None = None) -> list[dict]:
    """The catalog's rows matching ``where`` (see :func:`where_sql`), by start time."""
    sql, params = where_sql(where)
    cur = con.execute(f"SELECT * FROM runs WHERE {sql} ORDER BY start_time, path", params)
    names = [d[0] for d in cur.description]
    return [dict(zip(names, r)) for r in cur.fetchall()]
