"""ladle_twin_ros: live digital twin of a hot-metal charging crane pouring a ladle.

Physics and maths live in :mod:`ladle_twin_ros.core` (pure, typed, no rclpy);
:mod:`ladle_twin_ros.nodes` wraps them as thin rclpy nodes; :mod:`ladle_twin_ros.io`
reads and writes bags and bridges to plant systems.
"""

__version__ = "0.1.0"
