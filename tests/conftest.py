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
