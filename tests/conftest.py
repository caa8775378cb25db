"""Shared test setup: fixture paths, the study's material card, LIGGGHTS tests."""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import pytest
from potatodem.materials import MaterialCard

TESTS_DIR = Path(__file__).resolve().parent
# Built clumps are cached by content hash: one cache for the whole test session (and its
# subprocesses) keeps each clump built once per checkout, never shared with the user's.
os.environ.setdefault("POTATODEM_CACHE", str(TESTS_DIR.parent / ".pytest_cache" / "potatodem"))
# test modules share small builders through tests/helpers.py
if str(TESTS_DIR) not in sys.path:
    sys.path.insert(0, str(TESTS_DIR))


# the slowest test files, slowest first: collected first, so that pytest-xdist's per-file
# scheduling (make test) starts them at once and keeps every worker busy to the end
SLOW_FIRST = ("test_diagnosis_liggghts.py", "test_diagnosis_hopper.py", "test_diagnosis_foreign.py")


def pytest_collection_modifyitems(config, items):
    """The slowest files first (:data:`SLOW_FIRST`; each file's own order kept). Tests marked
    ``liggghts`` fail loudly where the binary is missing: a smoke test that silently skipped
    would let a broken install pass. Set POTATODEM_SKIP_LIGGGHTS=1 to run only the
    pure-Python tests on a machine without LIGGGHTS."""
    rank = {name: i for i, name in enumerate(SLOW_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))
    if os.environ.get("POTATODEM_SKIP_LIGGGHTS") != "1":
        return
    if shutil.which(os.environ.get("POTATODEM_LIGGGHTS", "liggghts")):
        return
    skip = pytest.mark.skip(reason="POTATODEM_SKIP_LIGGGHTS=1 and LIGGGHTS is not installed")
    for item in items:
        if "liggghts" in item.keywords:
            item.add_marker(skip)


# A single test (set-up, call and tear-down together) may take this long in CI; a longer
# one fails the run: move its claim to a smaller deck or to `make smoke`.
CI_TEST_LIMIT_S = 90.0
_TEST_SECONDS: dict[str, float] = {}


def pytest_runtest_logreport(report):
    """Add up each test's phases (on the xdist controller too, where reports arrive)."""
    _TEST_SECONDS[report.nodeid] = _TEST_SECONDS.get(report.nodeid, 0.0) + report.duration


def pytest_sessionfinish(session, exitstatus):
    """In CI, a test over :data:`CI_TEST_LIMIT_S` fails the session, named with its time."""
    if os.environ.get("CI", "").lower() not in ("1", "true", "yes"):
        return
    if hasattr(session.config, "workerinput"):  # an xdist worker: the controller judges
        return
    over = sorted(
        ((t, nodeid) for nodeid, t in _TEST_SECONDS.items() if t > CI_TEST_LIMIT_S),
        reverse=True,
    )
    if not over:
        return
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    lines = [f"{len(over)} test(s) took longer than {CI_TEST_LIMIT_S:g} s (CI's limit):"]
    lines += [f"  {t:7.1f} s  {nodeid}" for t, nodeid in over]
    if reporter is not None:
        reporter.ensure_newline()
    for line in lines:
        if reporter is not None:
            reporter.write_line(line, red=True)
        else:
            print(line)
    if session.exitstatus == 0:
        session.exitstatus = 1


@pytest.fixture
def liggghts_fixtures() -> Path:
    """Files LIGGGHTS 3.8.0 wrote for ``tests/fixtures/liggghts/in.fixtures``."""
    return TESTS_DIR / "fixtures" / "liggghts"


def pairs(potato_potato: float, potato_steel: float, steel_steel: float) -> dict:
    return {
        ("potato", "potato"): potato_potato,
        ("potato", "steel"): potato_steel,
        ("steel", "steel"): steel_steel,
    }


@pytest.fixture
def card() -> MaterialCard:
    """The Dutch No. 15 card by hand: G = 1.34 MPa, nu = 0.35, rho = 1200 kg/m3, EDEM contacts.

    Steel-steel values differ from potato-steel so that a mixed-up matrix shows.
    """
    return MaterialCard(
        density_kg_m3=1200.0,
        shear_modulus_pa=1.34e6,
        poisson_ratio={"potato": 0.35, "steel": 0.30},
        youngs_modulus_pa={"potato": 3.618e6, "steel": 2.0e11},
        pairs={
            "restitution": pairs(0.79, 0.707, 0.5),
            "friction": pairs(0.453, 0.445, 0.3),
            "rolling_friction": pairs(0.024, 0.269, 0.01),
        },
    )
