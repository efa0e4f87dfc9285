"""The live graph: the twin's nodes as OS processes, and a bag played through them.

- :mod:`~ladle_twin_ros.graph.launcher`: start the nodes (``--ros-args``), restart the ones that
  die, stop them all;
- :mod:`~ladle_twin_ros.graph.domains`: a replay's own ROS domain, on this host only;
- :mod:`~ladle_twin_ros.graph.player`: the bag player (inputs, ``/clock``, the recorder);
- :mod:`~ladle_twin_ros.graph.lockstep`: what a ``--fast`` replay waits for (pure);
- :mod:`~ladle_twin_ros.graph.reports`: the nodes' /diagnostics as the player keeps them (pure);
- :mod:`~ladle_twin_ros.graph.guard`: no other graph mixes into a replay, restarted nodes rejoin;
- :mod:`~ladle_twin_ros.graph.replay`: :func:`~ladle_twin_ros.graph.replay.replay`, the whole.

Only the player, the guard and the replay load rclpy.
"""


class GraphError(Exception):
    """The node graph cannot give a valid result (it did not come up, a node could not stay up,
    another graph shares its topics)."""
