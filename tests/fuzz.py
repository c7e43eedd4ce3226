"""Junk and damaged copies of every kind of input, fed to the CLI; run as a script:

    python tests/fuzz.py FOLDER [SEED]

writes the inputs into FOLDER and prints one JSON line per case: the reader, the file, what
the CLI did (exit status, stderr, seconds) and, where it did not refuse the input, whether the
library's own reader takes it as data.
Each case runs ``snapbench.cli.main`` in a forked child of this clean process (the same code
as the console command, without an interpreter start per case), with a 10 s limit.
"""

from __future__ import annotations

import json
import os
import random
import signal
import struct
import sys
import time
from pathlib import Path

DAMAGE = ("truncate", "flip", "zero", "insert", "garbage", "duplicate")


def _damage(data: bytes, rng: random.Random) -> tuple[str, bytes]:
    how = rng.choice(DAMAGE)
    n = len(data)
    if how == "truncate" or n < 4:
        return how, data[:rng.randrange(0, max(1, n))]
    i = rng.randrange(n)
    if how == "flip":
        b = bytearray(data)
        for _ in range(rng.randrange(1, 6)):
            j = rng.randrange(n)
            b[j] ^= 1 << rng.randrange(8)
        return how, bytes(b)
    if how == "zero":
        k = rng.randrange(1, 256)
        return how, data[:i] + bytes(min(k, n - i)) + data[i + k:]
    if how == "insert":
        junk = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40)))
        return how, data[:i] + junk + data[i:]
    if how == "duplicate":
        return how, data[:i] + data[i:i + rng.randrange(1, 200)] + data[i:]
    return how, bytes(rng.randrange(256) for _ in range(rng.randrange(0, 2000)))


# --- valid seeds of each kind ------------------------------------------------------------------


def _csv() -> bytes:
    rows = ["# Volume [mL],Pressure [Bar]"]
    for k in range(60):
        v = (k if k < 30 else 60 - k) * 0.02
        rows.append(f"{v:.4f},{0.13 * v * (1.5 - v):.5f}")
    return ("\n".join(rows) + "\n").encode()


def _sim_json() -> bytes:
    import numpy as np

    v = np.linspace(0, 1000, 40)
    p = 13 * (v / 350) * np.exp(1 - v / 350)
    return json.dumps({"params": {"theta_deg": 46, "units": {"p": "kPa", "v": "uL"}},
                       "p": {"infl": p.tolist(), "defl": p[::-1].tolist()},
                       "v": {"infl": v.tolist(), "defl": v[::-1].tolist()}}).encode()


def _midi() -> bytes:
    import io

    import mido

    mid = mido.MidiFile(ticks_per_beat=96)
    tr = mido.MidiTrack()
    mid.tracks.append(tr)
    for n in (62, 64, 65, 67, 64, 62):
        tr.append(mido.Message("note_on", note=n, velocity=64, time=0))
        tr.append(mido.Message("note_off", note=n, velocity=0, time=96))
    buf = io.BytesIO()
    mid.save(file=buf)
    return buf.getvalue()


def _rig_toml() -> bytes:
    return (b'name = "bench"\n[arduino]\nport = "sim"\n[pump]\nsyringe_volume_ml = 50.0\n'
            b'[transducer]\nchannel = "cDAQ1Mod1/ai0"\ngain_kpa_per_v = 50.0\n'
            b'[valve]\noutput = "pwm"\npin = 9\n[keys]\npins = { D4 = 4, G4 = 5 }\n')


def _answers() -> bytes:
    return b'assemble = true\ndegas = true\nreservoir = true\n"close-reservoir" = true\n'


def _study() -> bytes:
    pts = [{"theta_deg": 20 + 5 * i, "ts_over_ro": 0.05 + 0.02 * j, "status": "ok",
            "p_max_over_g": 0.01 * (i + j + 1), "p_min_over_g": 0.002 * (i + 1)}
           for i in range(4) for j in range(4)]
    return json.dumps({"points": pts, "provenance": {"model": "fuzz"}}).encode()


def _run_file(folder: Path) -> bytes:
    from snapbench.analysis.importers import read_csv
    from snapbench.analysis.importers import import_record

    csv = folder / "seed.csv"
    csv.write_bytes(_csv())
    h5 = folder / "seed.h5"
    import_record(h5, read_csv(csv), source="fuzz")
    return h5.read_bytes()


def _special_midi() -> list[bytes]:
    """Hand-made MIDI files that used to hang the reader: bars of no length, 2^28-tick deltas."""
    def file(track: bytes, tpb: int = 96) -> bytes:
        return (b"MThd" + struct.pack(">IHHH", 6, 0, 1, tpb)
                + b"MTrk" + struct.pack(">I", len(track)) + track)

    end = b"\x00\xff\x2f\x00"
    zero_bar = file(b"\x00\xff\x58\x04\x00\x02\x18\x08" + b"\x00\x90\x3c\x40" + end)
    huge = file(b"\xff\xff\xff\x7f\x90\x3c\x40" * 3 + end, tpb=1)  # 2^28 - 1 ticks, 3 times
    tiny_bar = file(b"\x00\xff\x58\x04\x01\x06\x18\x08" + b"\xff\xff\xff\x7f\x90\x3c\x40" + end,
                    tpb=1)
    return [zero_bar, huge, tiny_bar]


READERS = {
    # kind: (suffix, seed, argv for the file)
    "csv": (".csv", _csv, lambda f, d: ["analyze", f]),
    "csv-import": (".csv", _csv, lambda f, d: ["import", f, "--out", str(d / "imp.h5"),
                                               "--overwrite"]),
    "json": (".json", _sim_json, lambda f, d: ["analyze", f]),
    "h5": (".h5", None, lambda f, d: ["analyze", f]),
    "h5-resume": (".h5", None, lambda f, d: ["run", "pv", "--resume", f, "--yes"]),
    "midi": (".mid", _midi, lambda f, d: ["design", "sequence", "--midi", f]),
    "toml": (".toml", _rig_toml, lambda f, d: ["rig", "check", "--rig", f]),
    # a burst at 1 kPa ends an accepted run within its first strokes
    "answers": (".toml", _answers, lambda f, d: ["run", "pv", "--out", str(d / "a.h5"),
                                                 "--overwrite", "--answers", f, "--sim-fault",
                                                 "burst=1kPa"]),
    "study": (".json", _study, lambda f, d: ["design", "chart", "--study", f, "--out",
                                             str(d / "c.png")]),
}


def library_accepts(kind: str, path: str) -> bool:
    """Whether the library's own reader takes the file as data (then the CLI may go on)."""
    from snapbench.errors import InputError

    try:
        if kind in ("csv", "csv-import"):
            from snapbench.analysis.importers import read_csv

            read_csv(path)
        elif kind == "json":
            from snapbench.analysis.importers import read_simulation_json

            read_simulation_json(path)
        elif kind in ("h5", "h5-resume"):
            from snapbench.analysis.importers import load_record

            load_record(path)
            if kind == "h5-resume":
                return False  # an import's run file is complete: resume refuses it, exit 0
        elif kind == "midi":
            from snapbench.design.sequence.melodies import read_midi

            read_midi(path)
        elif kind == "toml":
            from snapbench.instruments.config import load

            load(path)
        elif kind == "answers":
            from snapbench.protocols.engine import Answers
            from snapbench.protocols.pv import PROMPTS

            Answers.from_file(path, PROMPTS)
        elif kind == "study":
            from snapbench.design.chart import Chart

            Chart.load(path)
    except InputError:
        return False
    return True


def run_forked(argv: list[str], timeout_s: float = 10.0) -> dict:
    """``snapbench.cli.main(argv)`` in a forked child: exit status, stdout, stderr, seconds."""
    import tempfile

    out = tempfile.TemporaryFile()
    err = tempfile.TemporaryFile()
    t0 = time.monotonic()
    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            os.dup2(out.fileno(), 1)
            os.dup2(err.fileno(), 2)
            os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
            sys.stdin = open(os.devnull)
            from snapbench.cli import main

            try:
                main(argv)
                code = 0
            except SystemExit as e:
                code = e.code if isinstance(e.code, int) else 1
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
    status = None
    while time.monotonic() - t0 < timeout_s:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        time.sleep(0.005)
    else:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        return {"exit": None, "stdout": "", "stderr": "", "seconds": timeout_s, "hung": True}
    seconds = time.monotonic() - t0
    out.seek(0)
    err.seek(0)
    rc = os.waitstatus_to_exitcode(status)
    return {"exit": rc, "stdout": out.read().decode(errors="replace")[-2000:],
            "stderr": err.read().decode(errors="replace")[-4000:], "seconds": seconds,
            "hung": False}


def cases(folder: Path, seed: int, per_reader: int):
    rng = random.Random(seed)
    h5 = _run_file(folder)
    for kind, (suffix, make, argv) in READERS.items():
        base = h5 if make is None else make()
        extra = _special_midi() if kind == "midi" else []
        for i in range(per_reader + len(extra)):
            if i < len(extra):
                how, data = "crafted", extra[i]
            else:
                how, data = _damage(base, rng)
            path = folder / f"{kind}-{i}{suffix}"
            path.write_bytes(data)
            yield kind, how, str(path), argv(str(path), folder)


def main() -> None:
    folder = Path(sys.argv[1])
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    per_reader = int(sys.argv[3]) if len(sys.argv) > 3 else 40
    folder.mkdir(parents=True, exist_ok=True)
    os.environ.pop("SNAPBENCH_DEBUG", None)
    from snapbench.errors import InputError, bounded

    for kind, how, path, argv in cases(folder, seed, per_reader):
        r = run_forked(argv)
        # what the CLI did not refuse, the library's own reader is asked about: it must
        # have taken the file as data (else the refusal was owed)
        accepted = False
        if r["exit"] != 2:
            try:
                accepted = bounded(library_accepts, kind, path, timeout_s=10.0, what=path)
            except InputError as e:
                accepted = f"reader failed: {e}"
        print(json.dumps({"kind": kind, "how": how, "path": path, "accepted": accepted, **r}),
              flush=True)


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).parent))
    main()
