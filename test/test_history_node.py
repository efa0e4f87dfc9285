"""history_node against a real PostgreSQL server on loopback: each twin/charges summary stored;
the server stopped while a charge finishes (the node keeps it on disk, says WARN, retries) and
started again (stored then, nothing twice); a restarted node hears the shift again, no row twice."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Callable
from pathlib import Path

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from helpers.postgres import pg_bin, postgres_server
from ladle_twin_msgs.msg import ChargeSummary

from ladle_twin_ros.history.store import History
from ladle_twin_ros.nodes.common import SHIFT_QOS, to_stamp
from ladle_twin_ros.topics import CHARGES_TOPIC, DIAGNOSTICS_TOPIC

pytestmark = pytest.mark.skipif(pg_bin() is None, reason="no PostgreSQL server installed (Debian package "
                                                          "postgresql; .ci/run installs it)")


def _summary(charge_id: int, start: float) -> ChargeSummary:
    msg = ChargeSummary(charge_id=charge_id, end_reason="set down", initial_mass=330e3 + charge_id,
                        poured_mass=320e3, mean_error_percent=0.3 + 0.01 * charge_id,
                        mean_error_percent_first75=0.2, sample_count=900, flow_resistance_coefficient=0.32,
                        optimum_flow_resistance_coefficient=float("nan"))
    to_stamp(start, msg.start)
    to_stamp(start + 120.0, msg.end)
    to_stamp(start + 120.0, msg.header.stamp)
    return msg


def test_a_live_charge_waits_on_disk_while_the_database_is_away(tmp_path: Path) -> None:
    ns = f"/hist_{uuid.uuid4().hex[:8]}"
    pending = tmp_path / "pending.jsonl"
    with postgres_server() as server:
        url = server.create_database("live")
        node_cmd = [sys.executable, "-m", "ladle_twin_ros.nodes.history_node", "--ros-args", "-r", f"__ns:={ns}",
                    "-p", f"history:={url}", "-p", f"pending_file:={pending}", "-p", "retry_period:=0.5",
                    "-p", "diagnostics_period:=0.2"]
        proc = subprocess.Popen(node_cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        rclpy.init()
        node = rclpy.create_node("history_feed_test", namespace=ns)
        pub = node.create_publisher(ChargeSummary, CHARGES_TOPIC, SHIFT_QOS)
        report: dict[str, object] = {}

        def on_diag(msg: DiagnosticArray) -> None:
            status = msg.status[0]
            report.update(level=status.level[0], message=status.message,
                          **{kv.key: kv.value for kv in status.values})
        node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, on_diag, 10)

        def stored() -> list[dict[str, object]]:
            with History(url) as history:
                return history.charges()

        def until(done: Callable[[], bool], what: str, timeout: float = 60.0) -> None:
            end = time.monotonic() + timeout
            while not done():
                assert time.monotonic() < end, f"no {what} within {timeout} s; last report {report}"
                rclpy.spin_once(node, timeout_sec=0.1)
        try:
            until(lambda: pub.get_subscription_count() > 0 and bool(report), "history node")
            pub.publish(_summary(1, 10.0))
            until(lambda: report.get("stored") == "1", "first charge stored")
            server.stop()  # the database away while the next charge finishes
            pub.publish(_summary(2, 140.0))
            until(lambda: report.get("pending") == "1" and report.get("level") == 1, "WARN with the charge pending")
            assert pending.exists() and "not stored yet" in str(report["message"])
            server.start()
            until(lambda: report.get("pending") == "0" and report.get("level") == 0, "the pending charge stored")
            rows = stored()
            assert sorted(int(str(r["charge_index"])) for r in rows) == [1, 2]
            assert {r["source"] for r in rows} == {"live"} and all(r["crane"] == ns for r in rows)
            assert rows[1]["optimum_c"] is None and rows[1]["mean_error_percent"] == pytest.approx(0.32)
            # a restarted node hears the shift so far again (transient-local): still one row each
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=30)
            again = tmp_path / "again.jsonl"  # in its report: not the last process's, still in flight
            proc = subprocess.Popen([*node_cmd, "-p", f"pending_file:={again}"], stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, text=True)
            until(lambda: report.get("pending_file") == str(again) and report.get("stored") == "2",
                  "the shift heard again")
            assert len(stored()) == 2
        finally:
            node.destroy_node()
            rclpy.shutdown()
            proc.send_signal(signal.SIGTERM)
            out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0 and "Traceback" not in out, out
