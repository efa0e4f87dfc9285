"""Child process for the pour-controller graph test: the rest of the plant around the twin.

Publishes the crane's load cells (10 Hz, the twin's HM on the main hoist: the twin stands for
the real crane), an enabled PourTarget, and after ``pour_s`` s of the controller saying
"pouring" a disabled one. Prints one JSON line per twin/pour received (wall time, tilt, flow,
the controller's state from /diagnostics) and exits once the controller says how its pour
ended ("last_end") or at the deadline.

    python pour_bench_plant.py NAMESPACE RATE_KG_S POUR_S DEADLINE_S
"""

import json
import sys
import time
from dataclasses import dataclass

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from ladle_twin_msgs.msg import LoadCells, PourState, PourTarget
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import ok, try_shutdown

from ladle_twin_ros.core.plant import load_plant

CHARGE = 331500.0


@dataclass
class _Heard:
    hm: float = CHARGE  # kg, the twin's HM: what the load cells weigh
    controller: str = ""  # the controller's state and reason
    pouring_since: float | None = None  # monotonic time the controller first said "pouring"
    ended: str = ""  # how the controller's pour ended


def main() -> int:
    ns, rate, pour_s, deadline_s = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
    plant = load_plant()
    rclpy.init()
    node = rclpy.create_node("pour_bench_plant", namespace=ns)
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
    twin_qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    cells = node.create_publisher(LoadCells, "crane/load_cells", reliable)
    target = node.create_publisher(PourTarget, "crane/pour_target", reliable)
    state = _Heard()

    def on_pour(msg: PourState) -> None:
        state.hm = msg.remaining_mass
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        print(json.dumps({"t": time.monotonic(), "stamp": stamp, "tilt": msg.tilt_angle, "rate": msg.mass_flow_rate,
                          "poured": msg.poured_mass, "initial": msg.initial_mass,
                          "controller": state.controller}), flush=True)

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.endswith("/pour_controller_node"):
                values = {kv.key: kv.value for kv in status.values}
                state.controller = values.get("state", "") + (f": {values['reason']}" if values.get("reason")
                                                                 else "")
                state.ended = values.get("last_end", "")

    node.create_subscription(PourState, "twin/pour", on_pour, twin_qos)
    node.create_subscription(DiagnosticArray, "diagnostics", on_diagnostics, 50)

    def tick() -> None:
        now = node.get_clock().now().to_msg()
        msg = LoadCells()
        msg.header.stamp, msg.header.frame_id = now, "crane"
        msg.main_hoist_kg = state.hm + plant.ladle.empty_mass + plant.crane.main_hook_mass
        msg.aux_hoist_kg = plant.crane.aux_hook_mass
        cells.publish(msg)
        if state.controller.startswith("pouring") and state.pouring_since is None:
            state.pouring_since = time.monotonic()
        since = state.pouring_since
        disable = since is not None and time.monotonic() - since > pour_s
        t = PourTarget()
        t.header.stamp = now
        t.rate, t.total, t.enable = rate, 0.0, not disable
        target.publish(t)

    node.create_timer(0.1, tick)
    end = time.monotonic() + deadline_s
    try:
        while time.monotonic() < end and ok() and not state.ended:
            rclpy.spin_once(node, timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    print(json.dumps({"final": state.ended}), flush=True)
    node.destroy_node()
    try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
