"""foxglove_node: the twin's topics over the Foxglove WebSocket protocol (foxglove-sdk).

Each topic of :data:`~ladle_twin_ros.topics.MESSAGE_TYPES` (in this node's
namespace) becomes a channel named by its full ROS name, carrying the CDR bytes
as received (no re-encoding) with the ROS 2 message definition as its schema,
logged at the message's header stamp. Listens on ``host``:``port``
(127.0.0.1:8765 by default: loopback unless configured otherwise). Open
config/foxglove_layout.json in Foxglove for tilt, flow, poured vs measured
mass and joint friction.
"""

from __future__ import annotations

import importlib
from typing import Any

import foxglove
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from ladle_twin_ros.io.bag import cdr_header_stamp
from ladle_twin_ros.io.foxglove_view import message_definition
from ladle_twin_ros.nodes.common import OK, SHIFT_QOS, TwinNode, run_node
from ladle_twin_ros.params import FoxgloveParams
from ladle_twin_ros.topics import CHARGES_TOPIC, MESSAGE_TYPES

# A viewer: best effort, keeps up with the newest rather than holding the twin back.
VIEW_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)


def message_class(typename: str) -> Any:
    """The rclpy class of ``pkg/msg/Name``."""
    package, _, name = typename.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class FoxgloveNode(TwinNode[FoxgloveParams]):
    def __init__(self) -> None:
        super().__init__("foxglove_node", FoxgloveParams)
        host, port = self.params.host, self.params.port
        self.server = foxglove.start_server(name=f"ladle_twin{self.get_namespace().rstrip('/')}", host=host,
                                            port=port)
        self.forwarded = 0
        self.channels: dict[str, foxglove.Channel] = {}
        for topic, typename in MESSAGE_TYPES.items():
            full = self.resolve_topic_name(topic)
            self.channels[full] = foxglove.Channel(full, message_encoding="cdr", schema=foxglove.Schema(
                name=typename, encoding="ros2msg", data=message_definition(typename)))
            # the shift's summaries as kept for late readers (a few per hour, all of them matter)
            qos = SHIFT_QOS if topic == CHARGES_TOPIC else VIEW_QOS
            self.create_subscription(message_class(typename), full, self._forwarder(full), qos, raw=True)
        self.get_logger().info(f"Foxglove WebSocket server on ws://{host}:{self.server.port} "
                               f"({len(self.channels)} channels)")

    def _forwarder(self, topic: str) -> Any:
        channel = self.channels[topic]

        def forward(raw: bytes) -> None:
            try:
                stamp = cdr_header_stamp(raw)
            except ValueError as exc:
                self.reject("no_header_stamp", f"{topic}: {exc}")
                return
            channel.log(raw, log_time=max(0, round(stamp * 1e9)))
            self.forwarded += 1
        return forward

    def health(self) -> tuple[int, str, dict[str, str]]:
        return OK, "serving", {"port": str(self.server.port), "forwarded": str(self.forwarded)}

    def destroy_node(self) -> None:
        self.server.stop()
        super().destroy_node()


def main() -> int:
    return run_node(FoxgloveNode)


if __name__ == "__main__":
    raise SystemExit(main())

