"""Shared fixtures: a private ROS domain per test run so parallel runs do not cross-talk; every
test outside test/core is marked ``slow`` (processes, DDS, servers): ``pytest -m "not slow"``
runs the pure core in seconds."""

from __future__ import annotations

import os
import random

import pytest


@pytest.fixture(scope="session", autouse=True)
def _ros_domain() -> None:
    # Domain ids 0..101 are valid with Fast DDS default ports; keep clear of 0 (the default).
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(20, 99)))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if "core" not in item.path.parent.parts[-1:]:
            item.add_marker(pytest.mark.slow)
