from __future__ import annotations

import math

import pytest

from ladle_twin_ros.core.ladle_geometry import LadleGeometry, LadleTables
from ladle_twin_ros.core.plant import Plant, load_plant


@pytest.fixture(scope="session")
def plant() -> Plant:
    return load_plant()


@pytest.fixture(scope="session")
def geometry(plant: Plant) -> LadleGeometry:
    return LadleGeometry(plant.ladle)


@pytest.fixture(scope="session")
def tables(plant: Plant, geometry: LadleGeometry) -> LadleTables:
    return geometry.tables(plant.crane.min_tilt, plant.crane.max_tilt, math.radians(0.1))
