"""Build and install upstream's composition_interfaces with pip, for a venv of the ROS 2 Jazzy
PyPI wheels: ``make`` copies its srv/ files here from ../shared/vendor, then
``pip install --no-build-isolation ./msg_defs/composition_interfaces`` (see ../interface_wheel.py)."""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from interface_wheel import interface_setup  # noqa: E402

interface_setup(HERE, "composition_interfaces",
                "composition_interfaces (upstream's srv files) for a venv of the ROS 2 Jazzy PyPI wheels",
                "Apache-2.0")
