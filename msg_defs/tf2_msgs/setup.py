"""Build and install tf2_msgs/TFMessage with pip, for a venv of the ROS 2 Jazzy PyPI wheels:
``pip install --no-build-isolation ./msg_defs/tf2_msgs`` (see ../interface_wheel.py)."""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from interface_wheel import interface_setup  # noqa: E402

interface_setup(HERE, "tf2_msgs", "tf2_msgs/TFMessage for a venv of the ROS 2 Jazzy PyPI wheels",
                "BSD-3-Clause")
