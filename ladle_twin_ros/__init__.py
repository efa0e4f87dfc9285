"""ladle_twin_ros: live digital twin of a hot-metal charging crane pouring a ladle.

Physics and maths live in :mod:`ladle_twin_ros.core` (pure, typed, no rclpy);
:mod:`ladle_twin_ros.nodes` wraps them as thin rclpy nodes; :mod:`ladle_twin_ros.io`
reads and writes bags and bridges to plant systems.
"""

import os

__version__ = "0.1.0"

# One BLAS thread a process: each of the twin's processes (a node, a tool, a batch worker) does
# its small linear algebra (3 x 3 covariances, 64-point quadratures) on one thread, where
# OpenBLAS's default pool of a thread per core buys nothing and costs every process about
# 0.2 CPU-s as it starts (docs/performance.md). Before numpy loads; a value already set is kept,
# and the processes this one starts inherit it.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
