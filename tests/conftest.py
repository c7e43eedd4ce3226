import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
# the live window's tests are headless: Qt draws offscreen, here and in child processes
os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

from hypothesis import settings  # noqa: E402

# Deterministic property tests: the same examples on every machine and in CI, and no
# per-example deadline (timing belongs in benchmarks, not tests).
settings.register_profile("default", derandomize=True, print_blob=True, deadline=None)
settings.load_profile("default")

# The longest files first. `./dev test` runs the suite on two workers, a file to a worker
# (`--dist loadfile --no-loadscope-reorder`: a module's fixtures, some whole-chain runs, are
# made once, and the files go out in this order). Each worker starts with two files, the
# first worker the 1st and 3rd, the second the 2nd and 4th; after that a worker takes the
# next file as it finishes one. So the README's one long test (about 320 s) starts at once,
# making the shared `./dev demo` and calibration loop (tests/shared.py) as it goes; the other
# worker starts with the live window's gallery, which needs neither, and comes to the
# calibration and closed-loop files, which read them, once they are made (instead of
# waiting on their lock). The order comes from a two-worker run's `--durations`. A file
# missing here runs later.
LONGEST_FIRST = ("test_readme.py", "test_live.py", "test_melodies.py", "test_calibration.py",
                 "test_closedloop.py", "test_fuzz.py", "test_shell.py",
                 "test_coupled.py", "test_fatigue.py", "test_chart.py", "test_piano.py",
                 "test_hil.py", "test_analysis.py", "test_catalog.py", "test_metadata.py",
                 "test_slope.py", "test_resume.py", "test_faults.py", "test_plugins.py")


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable in a file
