"""Every command in the README's examples, run as written (with small inputs where a command
would take minutes: noted in SMALL), and each example's shown output compared with what the
command prints now (timings, dates and device names aside)."""

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from shared import DEMO, PAPER_LOOP, shared_run

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()

# commands that would take minutes as written get these arguments added (a smaller grid, a
# coarser mesh): the README shows the real ones
SMALL = {
    "design simulate": ["--mesh", "2"],
    "design study --workers": ["--theta", "44:46:2", "--ts", "0.12:0.14:0.02", "--mesh", "2"],
    "design grid": ["--n-max", "6"],
    "run sweep": ["--cycles", "1", "--volume", "600"],
    "run load": ["--cycles", "1", "--volume", "600"],
    "run piano": ["--pv-cycles", "1"],
    "demo --nominal": ["--pv-cycles", "1"],
    "demo --notes": ["--pv-cycles", "1"],
    "demo --world": ["--pv-cycles", "2"],
    "demo --midi": ["--pv-cycles", "1"],
    "run fatigue --rig": ["--cycles", "200", "--schedule", "100", "--recovery", "10min",
                          "--pv-cycles", "1", "--volume", "600"],
}
EXIT = {  # what the README says these end with
    "--sim-fault leak=0.05": 1,
    '--notes "A B C B A C A"': 1,
}


def blocks():
    """The README's fenced blocks: (commands with their shown output or None, in order)."""
    out = []
    for lang, body in re.findall(r"```([a-z]*)\n(.*?)```", README, re.S):
        if lang not in ("", "sh", "console"):  # a Python example: tests/test_api.py runs it
            continue
        lines = body.rstrip("\n").split("\n")
        if any(line.startswith("$ ") for line in lines):
            cmd, shown = None, []
            for line in lines:
                if line.startswith("$ "):
                    if cmd:
                        out.append((cmd, shown))
                    cmd, shown = line[2:], []
                elif cmd:
                    shown.append(line)
            out.append((cmd, shown))
        else:
            for line in lines:
                if line.startswith(("snapbench ", "./dev ")):
                    out.append((line.split("  #")[0].strip(), None))
    # a command listed and also shown with its output later runs once, where it is shown
    shown_later = {cmd for cmd, shown in out if shown is not None}
    return [(c, s) for c, s in out if s is not None or c not in shown_later]


def normalise(text: str) -> list[str]:
    text = re.sub(r"in [0-9.]+ ms", "in <t> ms", text)
    text = re.sub(r"\S*pv-\d{8}-\d{6}\.h5", "<run>", text)
    text = re.sub(r"\S*demo-\d{8}-\d{6}", "<demo>", text)
    text = re.sub(r"/dev/pts/\d+", "<pty>", text)
    return [line.rstrip() for line in text.strip("\n").split("\n")]


def matches(shown: list[str], got: list[str]) -> bool:
    shown = normalise("\n".join(shown))
    if len(got) < len(shown):
        return False
    for a, b in zip(shown, got):
        if a.endswith("..."):
            if not b.startswith(a[:-3].rstrip()):
                return False
        elif a != b:
            return False
    return True


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    """A folder with the files the README's placeholders stand for."""
    d = tmp_path_factory.mktemp("readme")
    rows = ["# Volume [mL],Pressure [Bar]"]
    for k in range(120):
        v = (k if k < 60 else 120 - k) * 0.0125
        rows.append(f"{v:.5f},{0.13 * v * (1.5 - v) + 0.02 * (v > 0.6 and k < 60):.5f}")
    (d / "DATA.csv").write_text("\n".join(rows) + "\n")
    from snapbench.design.sequence.melodies import builtin, write_midi

    write_midi(d / "FILE.mid", builtin("ode-to-joy"))
    (d / "sims").mkdir()
    return d


def _argv(cmd: str, d: Path, seen: dict) -> list[str]:
    import shlex

    args = shlex.split(cmd)
    if args[0] == "snapbench":
        args = [sys.executable, "-m", "snapbench.cli", *args[1:]]
    else:
        args = [str(ROOT / "dev"), *args[1:]]
    for i, a in enumerate(args):
        if a == "RUN.h5":
            if args[i - 1] == "--out" and "run.h5" in seen:
                seen["n"] = seen.get("n", 0) + 1
                args[i] = f"out{seen['n']}.h5"
            else:
                args[i] = "run.h5"
                seen["run.h5"] = True
    for key, extra in SMALL.items():
        if key in cmd:
            for opt, value in zip(extra[::2], extra[1::2]):
                if opt in args:
                    args[args.index(opt) + 1] = value
                else:
                    args += [opt, value]
    return args


def test_every_readme_command_runs_and_shows_what_the_readme_shows(bench, tmp_path_factory):
    seen: dict = {}
    report = []
    for cmd, shown in blocks():
        if cmd.startswith("./dev test"):
            continue  # the suite this test is part of
        env = {**os.environ, "SNAPBENCH_RUNS": str(bench / "runs")}
        argv = _argv(cmd, bench, seen)
        if argv in (DEMO, PAPER_LOOP):
            # the same run the closed-loop and calibration tests read: made once
            t0 = time.monotonic()
            p = shared_run(tmp_path_factory, argv)
            report.append(f"{time.monotonic() - t0:6.1f} s  {cmd} (shared)")
            shutil.copytree(p.folder, bench, dirs_exist_ok=True)
            assert p.returncode == 0, f"{cmd}: exit {p.returncode}\n{p.stderr[-2000:]}"
            assert "Traceback" not in p.stderr, cmd
            if shown is not None:
                assert matches(shown, normalise(p.stdout)), f"{cmd}:\n{p.stdout}"
            continue
        if "sim serve" in cmd:  # serves until stopped: its first two lines are its answer
            proc = subprocess.Popen(argv, cwd=bench, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
            first = [proc.stdout.readline().split()[0], proc.stdout.readline().split()[0]]
            proc.terminate()
            assert proc.wait(10) == 0 and first == ["PTY", "DAQ"], cmd
            continue
        t0 = time.monotonic()
        p = subprocess.run(argv, cwd=bench, capture_output=True, text=True, timeout=900, env=env)
        report.append(f"{time.monotonic() - t0:6.1f} s  {cmd}")
        want = next((code for key, code in EXIT.items() if key in cmd), 0)
        assert p.returncode == want, f"{cmd}: exit {p.returncode}\n{p.stderr[-2000:]}"
        assert "Traceback" not in p.stderr, cmd
        if shown is not None:
            assert matches(shown, normalise(p.stdout)), f"{cmd}:\n{p.stdout}"
        if cmd.endswith("--out sim.json") or "--out sim.json " in cmd + " ":
            shutil.copy(bench / "sim.json", bench / "sims" / "sim.json")
    print("\n".join(report))
    assert len(report) >= 25
