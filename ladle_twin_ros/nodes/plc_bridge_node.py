"""plc_bridge_node: OPC UA client of the crane PLC -> crane/hoist_cmd, crane/load_cells,
crane/ladle_angle.

Endpoint, security and the tag map come from ``plc_config`` (YAML, example
config/plc_reference.yaml; the session: :mod:`ladle_twin_ros.opcua.plc_client`). The OPC UA
client runs on its own asyncio thread, subscribes to the tags, and reconnects with doubling
back-off when the PLC goes away; meanwhile /diagnostics says STALE and nothing is published.
A refusal on certificates or credentials is logged once as an error, /diagnostics says ERROR
with the reason, and the bridge retries every ``reconnect_max_s`` (a trusted certificate or
corrected password is taken without a restart). After a
reconnection a message goes out only once all its fields were received again
(no zero-filling, no stale values). Bad tag values are dropped and counted.
Messages are stamped with the PLC's SourceTimestamp (``timestamps: source``, the
default) or the bridge's clock on arrival (``timestamps: receive``).
"""

from __future__ import annotations

import asyncio
import contextlib
import datetime
import logging
import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from asyncua.ua.status_codes import StatusCodes
from rclpy.guard_condition import GuardCondition

from ladle_twin_ros.nodes.common import (
    ERROR,
    MESSAGE_CLASSES,
    OK,
    STALE,
    TwinNode,
    run_node,
    to_stamp,
)
from ladle_twin_ros.opcua.loop_thread import LoopThread
from ladle_twin_ros.opcua.plc_client import PlcConnected, PlcLost, follow_plc
from ladle_twin_ros.opcua.plc_tags import (
    MESSAGE_TOPICS,
    BadTagValueError,
    MessageAssembler,
    PlcSample,
    load_plc_config,
)
from ladle_twin_ros.params import PlcBridgeParams
from ladle_twin_ros.resources import config_path
from ladle_twin_ros.topics import PLC_BRIDGE_NODE

HOLD_AT_LEAST = 0.1  # s a partial sample waits for the rest when no publish response follows it


@dataclass(frozen=True)
class _TagValue:
    node_id: str
    value: Any
    source_time: float | None  # the PLC's SourceTimestamp, s since the epoch


@dataclass(frozen=True)
class _BadStatus:
    detail: str  # e.g. "ns=2;s=Crane.MainHoist.Load_t: status BadSensorFailure"


@dataclass(frozen=True)
class _BatchEnd:
    """The data changes of one publish response are all queued before it."""


_Update = _TagValue | _BadStatus | PlcConnected | PlcLost | _BatchEnd


def _hold(publishing_interval: float) -> float:
    """How long (s of wall time) a sample not all of whose tags came waits for the rest when no
    publish response comes after it (nothing else on the PLC changed). With responses coming,
    the next one's end closes it (:meth:`MessageAssembler.end_batch`): no wall time decides then,
    however loaded the machine."""
    return max(4.0 * publishing_interval, HOLD_AT_LEAST)


class _Handoff:
    """The OPC UA thread's updates for the ROS thread: queued, each publish response's data
    changes followed by a :class:`_BatchEnd` (asyncua runs each data change in a task of its own,
    all ready before the callback queued behind them), and the executor woken then."""

    def __init__(self, wake: GuardCondition, hold: float) -> None:
        self.queue: queue.Queue[_Update] = queue.Queue()
        self._wake, self.hold = wake, hold
        self._pending = False

    def put(self, update: _Update) -> None:
        self.queue.put(update)
        if not self._pending:
            self._pending = True
            asyncio.get_running_loop().call_soon(self._fire)

    def _fire(self) -> None:
        self._pending = False
        self.queue.put(_BatchEnd())
        self._wake.trigger()
        # once more after ``hold``: a sample not all of whose tags changed goes out then
        asyncio.get_running_loop().call_later(self.hold, self._wake.trigger)


class _Handler:
    """asyncua subscription handler: hands each data change to the ROS thread."""

    def __init__(self, updates: _Handoff) -> None:
        self.updates = updates

    def datachange_notification(self, node: Any, val: Any, data: Any) -> None:
        value = data.monitored_item.Value
        status = value.StatusCode
        if status is not None and not status.is_good():
            if status.value != StatusCodes.BadWaitingForInitialData:  # that one is just "no value yet"
                self.updates.put(_BadStatus(f"{node.nodeid.to_string()}: status {status.name}"))
            return
        source = value.SourceTimestamp
        if source is not None and source.tzinfo is None:  # OPC UA DateTime is UTC
            source = source.replace(tzinfo=datetime.UTC)
        self.updates.put(_TagValue(node.nodeid.to_string(), val,
                                   source.timestamp() if source is not None else None))


class PlcBridgeNode(TwinNode[PlcBridgeParams]):
    def __init__(self) -> None:
        super().__init__(PLC_BRIDGE_NODE, PlcBridgeParams)
        path = self.params.plc_config or str(config_path("plc_reference.yaml"))
        self.config = load_plc_config(Path(path))
        self.assembler = MessageAssembler(self.config.tags, window=self.config.sample_window_ms / 1000.0)
        topics = {MESSAGE_TOPICS[t.message] for t in self.config.tags}
        self.pubs = {t: self.writer(t) for t in topics}
        self.connected = False
        self.connects = 0
        self.last_error = ""
        self.refused = False  # the last attempt failed on certificates or credentials
        self.data_at: float | None = None  # monotonic time of the last tag value
        self.outage_from: float | None = None  # the last tag value before the PLC went away
        self.last_outage: float | None = None  # s without data of the last outage that ended
        self._stop = threading.Event()
        # the bridge says in one line what went wrong with the PLC (log, /diagnostics); asyncua's
        # own log of the same events is tracebacks and session details
        logging.getLogger("asyncua").setLevel(logging.CRITICAL)
        # The OPC UA thread hands updates over and wakes the executor at once (no polling timer
        # on the way: a PLC tag reaches DDS as soon as its notification arrived); the tags of one
        # PLC sample come within a publishing interval of each other
        self.publishing_interval = self.config.publishing_interval_ms / 1000.0
        self.updates = _Handoff(self.create_guard_condition(self.drain), _hold(self.publishing_interval))
        self._opcua = LoopThread("opcua-client")
        self._opcua.start()
        self._client = self._opcua.submit(follow_plc(self.config, list(self.assembler.by_node),
                                                     _Handler(self.updates), self._report, self._stop))

    def _report(self, event: PlcConnected | PlcLost) -> None:
        """The session's start or loss, from the OPC UA thread: queued with the data changes."""
        if isinstance(event, PlcConnected):
            # a partial sample that no publish response follows is held some intervals of the
            # one the PLC revised to, not of the one asked for
            self.updates.hold = _hold(event.publishing_interval)
        self.updates.put(event)

    # --- ROS side (executor thread) ---------------------------------------------------------
    def drain(self) -> None:
        while True:
            try:
                item = self.updates.queue.get_nowait()
            except queue.Empty:
                # samples whose other tags did not come within the hold (a little less: the
                # wake-up after the hold must find it due, though this thread took the sample's
                # first tag a moment after it arrived)
                self.publish_all(self.assembler.flush(0.9 * _hold(self.publishing_interval)))
                return
            if isinstance(item, _BatchEnd):
                self.publish_all(self.assembler.end_batch())
            elif isinstance(item, PlcConnected):
                self._connected(item)
            elif isinstance(item, PlcLost):
                self._lost(item)
            elif isinstance(item, _BadStatus):
                self.reject("bad_status", item.detail)
            else:
                try:
                    closed = self.assembler.update(item.node_id, item.value, item.source_time)
                except BadTagValueError as exc:
                    self.reject(exc.kind, exc.detail)
                    continue
                self.got_input("plc")
                self.data_at = time.monotonic()
                if self.outage_from is not None:
                    self.last_outage, self.outage_from = self.data_at - self.outage_from, None
                self.publish_all(closed)

    def _connected(self, event: PlcConnected) -> None:
        self.connected = True
        self.refused = False
        self.connects += 1
        self.assembler.reset()
        self.publishing_interval = event.publishing_interval
        interval_ms = 1000 * event.publishing_interval
        revised = (f"; it revised the publishing interval to {interval_ms:g} ms"
                   if abs(interval_ms - self.config.publishing_interval_ms) > 1e-6 else "")
        self.get_logger().info(f"connected to the PLC at {self.config.endpoint}{revised}")

    def _lost(self, event: PlcLost) -> None:
        self.refused = event.permanent
        if self.refused and event.reason != self.last_error:
            self.get_logger().error(f"PLC connection refused: {event.reason}")
        elif not self.refused and (self.connected or self.connects == 0):
            self.get_logger().warning(f"PLC connection lost or refused ({event.reason}); retrying")
        if self.outage_from is None:
            self.outage_from = self.data_at if self.data_at is not None else time.monotonic()
        self.connected = False
        self.last_error = event.reason
        self.publish_all(self.assembler.flush())  # what arrived before the loss stands
        self.assembler.reset()

    def publish_all(self, samples: list[PlcSample]) -> None:
        for sample in samples:
            self.publish(sample)

    def publish(self, sample: PlcSample) -> None:
        topic = MESSAGE_TOPICS[sample.message]
        msg = MESSAGE_CLASSES[topic]()
        for name, value in sample.fields.items():
            setattr(msg, name, value)
        if sample.message == "ladle_angle":
            msg.source = self.config.angle_source
        if self.config.timestamps == "source" and sample.source_time is not None:
            to_stamp(sample.source_time, msg.header.stamp)
        else:
            msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = "crane"
        self.pubs[topic].publish(msg)

    def health(self) -> tuple[int, str, dict[str, str]]:
        values = {"endpoint": self.config.endpoint, "connects": str(self.connects),
                  "publishing_interval_ms": f"{1000 * self.publishing_interval:g}"}
        if self.outage_from is not None:
            values["without_data_s"] = f"{time.monotonic() - self.outage_from:.1f}"
        if self.last_outage is not None:
            values["last_outage_s"] = f"{self.last_outage:.1f}"
        if self.refused:
            return ERROR, f"PLC refused the connection: {self.last_error}", values
        if not self.connected:
            return STALE, f"PLC away, reconnecting ({self.last_error or 'not connected yet'})", values
        return OK, "connected", values

    def destroy_node(self) -> None:
        self._stop.set()
        with contextlib.suppress(Exception):  # the client loop ends within one check (0.5 s)
            self._client.result(timeout=5.0)
        self._opcua.stop()
        super().destroy_node()


def main() -> int:
    return run_node(PlcBridgeNode)


if __name__ == "__main__":
    raise SystemExit(main())
