"""The offline tools, over the same core objects as the nodes, in one process (no rclpy):

- :mod:`~ladle_twin_ros.offline.pipeline`: a charge replayed in angle or hoist mode, calibrated,
  the online estimator run over it;
- :mod:`~ladle_twin_ros.offline.report`: the Fig. 14 and stacked panels, Tables 3-4, report.md
  and report.html;
- :mod:`~ladle_twin_ros.offline.pour_trial`: a pour plan or the controller tried on the twin;
- :mod:`~ladle_twin_ros.offline.synthetic`: seeded synthetic charges (the sample bags, tests);
- :mod:`~ladle_twin_ros.offline.rows`: replay --json's charge rows, a bag's charges replayed into them;
- :mod:`~ladle_twin_ros.offline.batch`: a plant's archive on Dask (``ladle-twin batch``).
"""


class BatchError(Exception):
    """The cluster of a batch: a scheduler that is not there, a cluster that cannot start."""
