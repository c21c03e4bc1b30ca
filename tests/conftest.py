"""Shared test fixtures: one Taichi runtime (CPU, f64) for the whole session."""
import os
import sys

import pytest

# Make the checkout importable without an install (pip install -e . also works).
_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)

import tcallus.runtime  # noqa: E402


@pytest.fixture(scope="session", autouse=True)
def taichi_runtime():
    """Initialise Taichi once per test session (CPU; offline cache on)."""
    tcallus.runtime.init(arch="cpu")
    yield


#: The test tiers (README "Development"): the default tier runs on every ``pytest``;
#: ``slow`` (the second tier: subprocess CLIs, SIGKILL/signal resumes, worker deaths,
#: the 20-case fuzz, 1 vs 2 threads) runs with ``--runslow`` and in CI; ``study`` (long
#: studies such as the 300-case fuzz) runs only with ``--runstudy``.
TIERS = {"slow": "--runslow", "study": "--runstudy"}


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False,
                     help="also run the second tier (tests marked 'slow'; CI runs it)")
    parser.addoption("--runstudy", action="store_true", default=False,
                     help="also run the long studies (tests marked 'study'; not in CI)")


def pytest_collection_modifyitems(config, items):
    for marker, flag in TIERS.items():
        if config.getoption(flag):
            continue
        skip = pytest.mark.skip(reason=f"{marker} tier: run with {flag}")
        for item in items:
            if marker in item.keywords:
                item.add_marker(skip)
