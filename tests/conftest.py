"""Shared fixtures and the Hypothesis profiles.

``ci`` (the default, what the README's test command and CI run): derandomised, so the
same commit draws the same examples on every machine and every run, with no example
database carried between runs and no wall-clock deadline or time-based health check
(a slow machine must not change an outcome). ``fuzz`` (``FILMPLAN_HYPOTHESIS=fuzz``,
what ``python tests/fuzz.py`` runs): fresh random draws, failures kept in
``.hypothesis/fuzz`` and replayed first, 10 s per example.
"""

import copy
import os
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings
from hypothesis.database import DirectoryBasedExampleDatabase

sys.path.insert(0, str(Path(__file__).parent))

PROFILE_ENV = "FILMPLAN_HYPOTHESIS"
#: Seconds one fuzz example may take (the fuzz run's per-example budget).
FUZZ_DEADLINE_MS = 10_000

settings.register_profile(
    "ci",
    derandomize=True,
    database=None,
    deadline=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "fuzz",
    derandomize=False,
    database=DirectoryBasedExampleDatabase(
        Path(__file__).resolve().parents[1] / ".hypothesis" / "fuzz"
    ),
    deadline=FUZZ_DEADLINE_MS,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile(os.environ.get(PROFILE_ENV, "ci"))


def _address_space() -> int:
    """Bytes of virtual memory this process holds now (Linux)."""
    return int(Path("/proc/self/statm").read_text().split()[0]) * os.sysconf("SC_PAGE_SIZE")


if os.environ.get(PROFILE_ENV) == "fuzz" and Path("/proc/self/statm").exists():
    import resource

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_call(item):
        """Fuzz run: each test may grow its address space by at most the budget."""
        budget = float(os.environ.get("FILMPLAN_FUZZ_MEMORY_GIB", "1")) * 2**30
        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        resource.setrlimit(resource.RLIMIT_AS, (_address_space() + int(budget), hard))
        try:
            yield
        finally:
            resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


BASE_SCENE = {
    "format": "filmplan.scene/1",
    "name": "tiny",
    "seed": 0,
    "map": {"cell_size": 1.0, "rows": ["........", "...@@...", "........", "........"]},
    "drones": {"starts": [[0.5, 0.5], [7.5, 0.5]]},
    "actors": [{"id": "a1", "waypoints": [[0, 3.5, 3.5], [6, 6.5, 3.5]]}],
    "time": {"duration": 6.0},
}


@pytest.fixture
def scene_dict():
    """A small valid scene document, fresh for each test."""
    return copy.deepcopy(BASE_SCENE)
