"""foxglove_node: the twin's topics over the Foxglove WebSocket protocol (foxglove-sdk).

Each topic of :data:`~ladle_twin_ros.topics.MESSAGE_TYPES` (in this node's
namespace, or in each namespace of ``cranes``: one server for a melt shop's cranes)
becomes a channel named by its full ROS name, carrying the CDR bytes
as received (no re-encoding) with the ROS 2 message definition as its schema,
logged at the message's header stamp; the crane's ``/tf``, ``/tf_static`` and
``/robot_description`` too (:data:`~ladle_twin_ros.topics.VIEW_TYPES`, logged on
arrival: no header), the latched two sent again to each client that subscribes, so
a 3D panel opened late still draws the crane. Listens on ``host``:``port``
(127.0.0.1:8765 by default: loopback unless configured otherwise). Open
config/foxglove_layout.json in Foxglove for tilt, flow, poured vs measured
mass and joint friction.
"""

from __future__ import annotations

import importlib
import itertools
from typing import Any

import foxglove
from foxglove.websocket import ChannelView, Client, ServerListener
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from ladle_twin_ros.io.foxglove_view import message_definition
from ladle_twin_ros.io.stamps import cdr_header_stamp
from ladle_twin_ros.nodes import NodeConfigError
from ladle_twin_ros.nodes.common import LATCHED_QOS, OK, SHIFT_QOS, TwinNode, run_node
from ladle_twin_ros.params import FoxgloveParams
from ladle_twin_ros.topics import (
    CHARGES_TOPIC,
    FOXGLOVE_NODE,
    LATCHED_TOPICS,
    MESSAGE_TYPES,
    VIEW_TYPES,
    resolve_topic,
)

# A viewer: best effort, keeps up with the newest rather than holding the twin back.
VIEW_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)


def message_class(typename: str) -> Any:
    """The rclpy class of ``pkg/msg/Name``."""
    package, _, name = typename.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class Relatch(ServerListener):
    """Sends a latched topic's last message again when a client subscribes to it: the WebSocket
    protocol keeps no message for a late subscriber (a DDS transient-local reader gets it)."""

    def __init__(self) -> None:
        self.kept: dict[int, tuple[foxglove.Channel, bytes]] = {}  # by channel id

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        kept = self.kept.get(channel.id)
        if kept is not None:
            kept[0].log(kept[1])


class FoxgloveNode(TwinNode[FoxgloveParams]):
    def __init__(self) -> None:
        super().__init__(FOXGLOVE_NODE, FoxgloveParams)
        host, port = self.params.host, self.params.port
        self.forwarded = 0
        self.channels: dict[str, foxglove.Channel] = {}
        self.relatch = Relatch()
        cranes = self.params.crane_namespaces() or (self.get_namespace(),)
        for ns, (topic, typename) in itertools.product(cranes, {**MESSAGE_TYPES, **VIEW_TYPES}.items()):
            full = resolve_topic(topic, ns)
            self.channels[full] = foxglove.Channel(full, message_encoding="cdr", schema=foxglove.Schema(
                name=typename, encoding="ros2msg", data=message_definition(typename)))
            # the shift's summaries as kept for late readers (a few per hour, all of them matter)
            latched = topic in LATCHED_TOPICS
            qos = SHIFT_QOS if topic == CHARGES_TOPIC else LATCHED_QOS if latched else VIEW_QOS
            callback = self._forwarder(full, stamped=topic in MESSAGE_TYPES, latched=latched)
            self.create_subscription(message_class(typename), full, callback, qos, raw=True)
        name = "ladle_twin " + ", ".join(cranes) if len(cranes) > 1 else f"ladle_twin{cranes[0].rstrip('/')}"
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port, server_listener=self.relatch)
        except RuntimeError as exc:
            if "Address already in use" not in str(exc):  # foxglove-sdk says no more than that
                raise
            raise NodeConfigError(f"the Foxglove WebSocket server cannot listen on {host}:{port}: the port "
                                  "is in use (another server holds it: set another port)") from None
        self.get_logger().info(f"Foxglove WebSocket server on ws://{host}:{self.server.port} "
                               f"({len(self.channels)} channels)")

    def _forwarder(self, topic: str, stamped: bool, latched: bool) -> Any:
        channel = self.channels[topic]

        def forward(raw: bytes) -> None:
            log_time = None  # now
            if stamped:
                try:
                    log_time = max(0, round(cdr_header_stamp(raw) * 1e9))
                except ValueError as exc:
                    self.reject("no_header_stamp", f"{topic}: {exc}")
                    return
            if latched:
                self.relatch.kept[channel.id()] = (channel, raw)
            channel.log(raw, log_time=log_time)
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

