"""The real firmware on an emulated Uno: snapbench's sketch on ConfigurableFirmata 3.4.0, built
with avr-gcc and run in simavr (tests/hil/uno.c) with UART0 on a pty.

:func:`emulated_uno` starts one (a context manager); the drivers open its pty as they open
/dev/ttyACM0. The harness drives key pins and A0 and reports step pulses and PWM registers.
Everything that needs a program this project does not ship is looked for once and, where it
is missing, :func:`skip_reason` says what to install; the tests then skip with that line.
"""

from __future__ import annotations

import contextlib
import fcntl
import glob
import hashlib
import os
import shutil
import subprocess
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SKETCH = REPO / "instruments" / "firmware"
HARNESS = Path(__file__).resolve().parent / "hil" / "uno.c"
CORE = Path("/usr/share/arduino/hardware/arduino/avr/cores/arduino")
APT = "apt-get install gcc-avr avr-libc arduino-core-avr simavr libsimavr-dev libsimavrparts1"


def library() -> Path | None:
    """ConfigurableFirmata 3.4.0: $CONFIGURABLE_FIRMATA, else ../shared/firmware's tarball."""
    env = os.environ.get("CONFIGURABLE_FIRMATA")
    if env:
        return Path(env) if Path(env).exists() else None
    found = sorted(glob.glob(str(REPO.parent / "shared" / "firmware" / "ConfigurableFirmata-*.tar.gz")))
    return Path(found[-1]) if found else None


def skip_reason() -> str | None:
    """None when the emulated Uno can be built here, else one line saying what is missing."""
    missing = [t for t in ("avr-gcc", "avr-g++", "avr-objcopy", "gcc") if not shutil.which(t)]
    if not CORE.is_dir():
        missing.append("the Arduino core")
    if not Path("/usr/include/simavr/sim_avr.h").exists():
        missing.append("simavr's headers")
    if missing:
        return f"emulated Uno: {', '.join(missing)} missing ({APT})"
    if library() is None:
        return ("emulated Uno: ConfigurableFirmata 3.4.0 not found (../shared/firmware or "
                "$CONFIGURABLE_FIRMATA)")
    return None


def _key() -> str:
    h = hashlib.sha256()
    for path in sorted((SKETCH).rglob("*")) + [HARNESS]:
        if path.is_file():
            h.update(path.name.encode() + path.read_bytes())
    lib = library()
    h.update(str(lib).encode() + str(lib.stat().st_mtime_ns).encode())
    return h.hexdigest()[:16]


def build() -> tuple[Path, Path]:
    """(firmware ELF, harness binary), built once per source state into build/hil/."""
    out = REPO / "build" / "hil" / _key()
    elf, uno = out / "snapbench.elf", out / "uno"
    out.mkdir(parents=True, exist_ok=True)
    with open(out / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one build at a time (parallel test workers)
        if not elf.exists():
            r = subprocess.run([str(SKETCH / "build.sh"), "--library", str(library()), "--out",
                                str(out / "fw")], capture_output=True, text=True)
            if r.returncode:
                raise RuntimeError(f"firmware build failed:\n{r.stdout}\n{r.stderr}")
            os.replace(out / "fw" / "snapbench.elf", elf)
        if not uno.exists():
            r = subprocess.run(["gcc", "-O2", "-o", str(uno) + ".part", str(HARNESS), "-lsimavr",
                                "-lutil"], capture_output=True, text=True)
            if r.returncode:
                raise RuntimeError(f"simavr harness build failed:\n{r.stderr}")
            os.replace(str(uno) + ".part", uno)
    return elf, uno


class Uno:
    """One running emulated Uno. ``port``: its pty for the host."""

    def __init__(self, elf: Path, uno: Path) -> None:
        self.proc = subprocess.Popen([str(uno), str(elf)], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                     text=True, bufsize=1)
        self.port = ""
        for _ in range(10):
            line = self.proc.stdout.readline()
            if line.startswith("pty "):
                self.port = line.split()[1]
                break
        if not self.port:
            self.close()
            raise RuntimeError("the simavr harness did not start")
        self._t0 = self.stat()

    def _ask(self, line: str) -> str:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        reply = self.proc.stdout.readline().strip()
        if not reply or reply.startswith(("error", "crashed")):
            raise RuntimeError(f"emulated Uno: {line!r} -> {reply!r}")
        return reply

    def pin(self, pin: int, level: int | None) -> None:
        """Drive Arduino pin ``pin`` high (1), low (0), or let it go (None)."""
        self._ask(f"pin {pin} {-1 if level is None else int(level)}")

    def adc(self, channel: int, millivolts: float) -> None:
        self._ask(f"adc {channel} {int(round(millivolts))}")

    def follow(self, channel: int, pwm_pin: int, full_mv: float) -> None:
        """Analog input ``channel`` reads ``full_mv`` × the PWM duty of ``pwm_pin`` (a valve
        whose actual-value output tracks its setpoint)."""
        self._ask(f"follow {channel} {pwm_pin} {int(round(full_mv))}")

    def stat(self) -> dict:
        """Chip time ``t`` and wall time ``wall`` (s), step pulses ``fwd``/``rev`` by the
        direction pin's level, and ``dir``."""
        fields = dict(kv.split("=") for kv in self._ask("stat").split()[1:])
        return {k: float(v) if k in ("t", "wall") else int(v) for k, v in fields.items()}

    def pulses(self) -> list[tuple[float, int]]:
        """Each step pulse since the last call: (chip time µs, direction level)."""
        parts = self._ask("pulses").split()[2:]
        return [(float(t), int(d)) for t, d in (p.split(":") for p in parts)]

    def pwm(self, pin: int) -> dict:
        fields = dict(kv.split("=") for kv in self._ask(f"pwm {pin}").split()[2:])
        return {k: float(v) if k == "duty" else int(v) for k, v in fields.items()}

    def level(self, pin: int) -> int:
        return int(self._ask(f"level {pin}").split()[2])

    def reset(self) -> None:
        """What DTR does to a real Uno: the chip restarts and greets."""
        self._ask("reset")

    def speed(self) -> float:
        """The chip's speed since start: chip seconds per wall second (1.0 is real time)."""
        now = self.stat()
        wall = now["wall"] - self._t0["wall"]
        return (now["t"] - self._t0["t"]) / wall if wall > 0 else 1.0

    def wait_chip(self, seconds: float, timeout_s: float = 60.0) -> None:
        """Wait until ``seconds`` of chip time have passed (the chip may be slower than the
        wall clock)."""
        start = self.stat()["t"]
        deadline = time.monotonic() + timeout_s
        while self.stat()["t"] - start < seconds:
            if time.monotonic() > deadline:
                raise TimeoutError(f"the emulated chip did not run {seconds} s in {timeout_s} s")
            time.sleep(min(0.02, seconds / 4))

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.proc.stdin.write("quit\n")
            self.proc.stdin.flush()
        try:
            self.proc.wait(2)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


@contextlib.contextmanager
def emulated_uno():
    elf, uno = build()
    board = Uno(elf, uno)
    try:
        yield board
    finally:
        board.close()
