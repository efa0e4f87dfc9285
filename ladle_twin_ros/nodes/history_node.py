"""history_node: each finished charge on ``twin/charges`` into the charge history (docs/history.md).

A summary is kept on disk first (:class:`~ladle_twin_ros.history.pending.PendingCharges`, in the
node's state folder unless ``pending_file`` says where), then stored; while the database is away
the node retries every ``retry_period`` s and says WARN on /diagnostics with how many charges wait
and why, and stores them once it is back. ``twin/charges`` is transient-local, so a restarted
node hears the shift so far again: stored again, one row each (the store's upsert).
"""

from __future__ import annotations

from pathlib import Path

from ladle_twin_msgs.msg import ChargeSummary

from ladle_twin_ros import __version__
from ladle_twin_ros.history.pending import PendingCharges
from ladle_twin_ros.history.store import ChargeRow
from ladle_twin_ros.io.stamps import stamp_seconds
from ladle_twin_ros.nodes.common import OK, SHIFT_QOS, WARN, TwinNode, run_node
from ladle_twin_ros.params import HistoryParams
from ladle_twin_ros.topics import CHARGES_TOPIC, HISTORY_NODE


class HistoryNode(TwinNode[HistoryParams]):
    def __init__(self) -> None:
        super().__init__(HISTORY_NODE, HistoryParams)
        p = self.params
        folder = Path(p.state_dir) if p.state_dir else Path.cwd()
        self.pending = PendingCharges(Path(p.pending_file) if p.pending_file
                                      else folder / "history_pending.jsonl")
        self.stored = 0
        self.create_subscription(ChargeSummary, CHARGES_TOPIC, self.on_summary, SHIFT_QOS)
        self.create_timer(p.retry_period, self._flush, clock=self.wall_clock)
        self._flush()  # what an earlier process left

    def on_summary(self, msg: ChargeSummary) -> None:
        self.heard(CHARGES_TOPIC)
        crane = self.get_namespace()
        start = stamp_seconds(msg.start)
        self.pending.add(ChargeRow(
            source="live", bag="", bag_hash=f"live:{crane}:{start:.3f}", charge_index=msg.charge_id,
            start_s=start, end_s=stamp_seconds(msg.end), crane=crane,
            ladle_id=msg.ladle_id or None, heat_id=msg.heat_id or None, initial_hm_kg=msg.initial_mass,
            poured_hm_kg=msg.poured_mass, mean_error_percent=msg.mean_error_percent,
            mean_error_percent_first75=msg.mean_error_percent_first75, c=msg.flow_resistance_coefficient,
            optimum_c=msg.optimum_flow_resistance_coefficient, incomplete=msg.incomplete,
            joined_mid_charge=msg.joined_mid_charge, node_restarted=msg.node_restarted,
            inputs_missing=msg.inputs_missing, end_reason=msg.end_reason, twin_version=__version__))
        self._flush()

    def _flush(self) -> None:
        had_error = bool(self.pending.last_error)
        stored = self.pending.flush(self.params.history)
        self.stored += stored
        if stored and had_error:
            self.get_logger().info(f"the history database is back: {stored} charges stored")
        elif self.pending.last_error and not had_error:
            self.get_logger().warning(f"charges kept in {self.pending.path} until the database is back: "
                                      f"{self.pending.last_error}")

    def health(self) -> tuple[int, str, dict[str, str]]:
        waiting = len(self.pending.rows())
        values = {"stored": str(self.stored), "pending": str(waiting), "pending_file": str(self.pending.path)}
        if waiting:
            return WARN, f"{waiting} charges not stored yet: {self.pending.last_error or 'storing'}", values
        return OK, f"{self.stored} charges stored", values

    def destroy_node(self) -> None:
        waiting = len(self.pending.rows())
        if waiting:
            self.get_logger().error(f"stopping with {waiting} charges not stored: they wait in "
                                    f"{self.pending.path} for the next start with the same pending_file")
        super().destroy_node()


def main() -> int:
    return run_node(HistoryNode)


if __name__ == "__main__":
    raise SystemExit(main())
