"""Shared fixtures: a private ROS domain per test process so parallel runs (and pytest-xdist's
workers) do not cross-talk; every test outside test/core is marked ``slow`` (processes, DDS,
servers): ``pytest -m "not slow"`` runs the pure core in seconds."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
from helpers.postgres import PostgresServer, pg_bin, postgres_server

from ladle_twin_ros.graph.domains import claim_domain


@pytest.fixture(scope="session", autouse=True)
def _ros_domain() -> None:
    # Each test process claims a domain no other process of this host holds (the replays' own
    # flock), so two workers, or two suites, never share one; the default 0 is never taken.
    if "ROS_DOMAIN_ID" not in os.environ:
        os.environ["ROS_DOMAIN_ID"] = str(claim_domain(0))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@pytest.fixture(scope="module")
def postgres() -> Iterator[PostgresServer]:
    """A real PostgreSQL server on loopback, started for the test module (skipped without one)."""
    if pg_bin() is None:
        pytest.skip("no PostgreSQL server installed (Debian package postgresql; .ci/run installs it)")
    with postgres_server() as server:
        yield server


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if "core" not in item.path.parent.parts[-1:]:
            item.add_marker(pytest.mark.slow)
