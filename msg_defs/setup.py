"""Build and install the ``ladle_twin_msgs`` interface package with pip:
``pip install --no-build-isolation ./msg_defs`` (see interface_wheel.py)."""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from interface_wheel import interface_setup  # noqa: E402

interface_setup(HERE, "ladle_twin_msgs", "ROS 2 messages of the ladle_twin_ros digital twin", "Apache-2.0")
