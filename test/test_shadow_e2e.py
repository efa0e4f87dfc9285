"""The whole live chain with real servers on loopback: plc-sim (OPC UA server playing a charge
as PLC tags) -> plc_bridge_node -> the twin graph (DDS) -> hmi_server_node (OPC UA server,
Basic256Sha256) -> an asyncua client. The PLC is stopped for 10 s (of wall time) mid-pour and
restarted."""

from __future__ import annotations

import asyncio
import math
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from asyncua.client.client import Client
from helpers.hmi_client import connect_trusted
from helpers.ports import free_port

from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.io.charge import read_charge
from ladle_twin_ros.offline.pipeline import replay_angle
from ladle_twin_ros.offline.synthetic import ChargeSpec, write_charge
from ladle_twin_ros.opcua.certs import make_trial_certificates
from ladle_twin_ros.opcua.hmi_server import HEALTH_NODES, INITIAL
from ladle_twin_ros.resources import config_path
from ladle_twin_ros.topics import PLC_BRIDGE_NODE

CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]
C = 0.30
START_DELAY = 8.0  # s from the PLC's server up until its bag starts (the graph comes up meanwhile)
OUTAGE_RATE = 2.0  # plc-sim --rate of the outage test (time after it to reconnect on a loaded machine)
OUTAGE = (40.0, 60.0)  # bag time the PLC is away: 10 s of wall time at OUTAGE_RATE
STALE, WARN, OK = 3, 1, 0



class _Recorder:
    """asyncua subscription handler: (SourceTimestamp, value, arrival) per variable."""

    def __init__(self) -> None:
        self.samples: dict[str, list[tuple[float, Any, float]]] = {}

    def datachange_notification(self, node: Any, val: Any, data: Any) -> None:
        stamp = data.monitored_item.Value.SourceTimestamp
        name = node.nodeid.Identifier.rpartition("Crane1.")[2]
        self.samples.setdefault(name, []).append((stamp.timestamp(), val, time.time()))


E2E_SPEC = ChargeSpec("e2e_charge", 21, C, 331500.0, (0, 5, 20, 80), (0, 0, 30, 88))
# the looped charge: a shorter pour, so two rounds end soon
LOOP_SPEC = ChargeSpec("loop_charge", 22, C, 328000.0, (0, 5, 15, 50), (0, 0, 30, 88), ladle_id="L12",
                       heat_id="H26-0012", ladle_id_every_s=0.0)


class _Chain:
    """Configs (loopback ports of their own, trial certificates) and the commands of the chain."""

    def __init__(self, tmp_path: Path, rate: float = 1.0, loop: bool = False, spec: ChargeSpec = E2E_SPEC,
                 time_step: float | None = 0.005) -> None:
        plant = load_plant()
        self.spec = spec
        self.bag = write_charge(spec, plant, tmp_path)
        self.certs = make_trial_certificates(tmp_path / "certs")
        self.hmi_endpoint = f"opc.tcp://127.0.0.1:{free_port()}/ladle_twin/hmi"
        hmi_tree = yaml.safe_load(config_path("hmi_reference.yaml").read_text())
        hmi_tree.update(endpoint=self.hmi_endpoint, crane="Crane1")
        hmi_tree["security"].update(certificate=str(self.certs.server_certificate),
                                    private_key=str(self.certs.server_private_key),
                                    trusted_clients=str(self.certs.trusted_clients))
        hmi_tree["alarms"]["max_pour_rate"] = 50000.0
        (tmp_path / "hmi.yaml").write_text(yaml.safe_dump(hmi_tree))
        plc_tree = yaml.safe_load(config_path("plc_reference.yaml").read_text())
        plc_tree.update(endpoint=f"opc.tcp://127.0.0.1:{free_port()}/ladle_twin/plc", reconnect_min_s=0.2,
                        reconnect_max_s=1.0)
        (tmp_path / "plc.yaml").write_text(yaml.safe_dump(plc_tree))
        ns = f"/e2e_{uuid.uuid4().hex[:8]}"
        self.epoch = math.nan  # Unix time of the bag's start: the PLC says it once it is up
        self.sim_cmd = [*CLI, "plc-sim", str(self.bag), "--plc-config", str(tmp_path / "plc.yaml"),
                        "--rate", str(rate), *(["--loop"] if loop else [])]
        self.graph_cmd = [*CLI, "run", "--plc-config", str(tmp_path / "plc.yaml"), "--hmi-config",
                          str(tmp_path / "hmi.yaml"), "--c", str(C), "--namespace", ns, "--log-dir",
                          str(tmp_path / "logs"), *(["--time-step", str(time_step)] if time_step else [])]
        self.offline = replay_angle(read_charge(self.bag), plant, C)

    def shadow(self, recorder: _Recorder, names: tuple[str, ...],
               during: Callable[[Client, int], Awaitable[None]]) -> None:
        """Start the graph and plc-sim, subscribe the HMI's ``names`` into ``recorder``, run
        ``during(client, namespace index)``, then stop everything (``self.sim`` may be replaced)."""
        graph = subprocess.Popen(self.graph_cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        # the bag starts START_DELAY s after the PLC's server is up (started late on a loaded
        # machine, a PLC given a fixed epoch would skip the samples due before it)
        self.sim = subprocess.Popen([*self.sim_cmd, "--start-in", str(START_DELAY)], stdout=subprocess.PIPE,
                                    stderr=subprocess.DEVNULL, text=True)
        assert self.sim.stdout is not None
        line = self.sim.stdout.readline()
        assert "bag start at Unix time" in line, line
        self.epoch = float(line.split("bag start at Unix time ")[1].split()[0])

        async def watch() -> None:
            client = await self.connect()
            try:
                idx = await client.get_namespace_index("urn:ladle-twin:hmi")
                sub = await client.create_subscription(50, recorder)
                await sub.subscribe_data_change([client.get_node(f"ns={idx};s=Crane1.{n}") for n in names])
                await during(client, idx)
            finally:
                await client.disconnect()
        try:
            asyncio.run(watch())
        finally:
            _stop(self.sim, graph)

    async def connect(self) -> Client:
        return await connect_trusted(self.hmi_endpoint, self.certs, self.epoch + 60.0)  # up before the charge

    async def mean_error_at_the_end(self, client: Client, idx: int, deadline: float) -> float:
        """MeanWeightError once the HMI shows the pour's end (less 1 s: angle-mode output trails the
        last tilt sample by one period)."""
        end = self.spec.knots_s[-1] - 1.0
        await _newest_after(client, client.get_node(f"ns={idx};s=Crane1.PouredMass"), end, self, deadline)
        mean_error = await _newest_after(client, client.get_node(f"ns={idx};s=Crane1.MeanWeightError"),
                                         end, self, deadline + 5)
        return float(mean_error.Value.Value)

    def poured_vs_offline(self, recorder: _Recorder) -> tuple[float, np.ndarray]:
        """The worst |HMI PouredMass - offline| over the samples (kg), and the samples' bag times."""
        # NaN: not yet known; looping, the first round only
        known = [s for s in recorder.samples["PouredMass"]
                 if math.isfinite(s[1]) and s[0] - self.epoch <= self.spec.knots_s[-1] + 0.5]
        t = np.array([s[0] - self.epoch for s in known])
        poured = np.array([s[1] for s in known])
        expected = np.interp(t, self.offline.curve.time, self.offline.curve.poured_mass)
        # the whole charge, live (to the bag's end, its last tonnes still draining at 88 deg)
        assert poured.max() > 0.95 * float(self.offline.curve.poured_mass[-1]) and len(t) > 100
        return float(np.max(np.abs(poured - expected))), t


async def _until(done: Any, deadline: float, what: str) -> None:
    while not done():
        assert time.time() < deadline, f"timed out waiting for {what}"
        await asyncio.sleep(0.1)


async def _newest_after(client: Client, node: Any, bag_time: float, chain: _Chain, deadline: float) -> Any:
    """The variable's value once its SourceTimestamp reached ``bag_time`` (an unchanged value
    sends no notification, so this reads the newest one)."""
    while True:
        newest = await node.read_data_value()
        if newest.SourceTimestamp is not None and newest.SourceTimestamp.timestamp() - chain.epoch >= bag_time:
            return newest
        assert time.time() < deadline, f"the HMI never showed bag time {bag_time} s ({newest})"
        await asyncio.sleep(0.2)


def _stop(*procs: subprocess.Popen[Any]) -> None:
    for proc in procs:
        proc.send_signal(signal.SIGTERM)
    for proc in procs:
        proc.wait(timeout=30)


def test_plc_to_hmi_shadows_the_offline_replay_through_a_plc_outage(tmp_path: Path) -> None:
    # the crane model at its default 1 ms step here; the other chains at 5 ms, which changes
    # nothing they compare (angle mode: the crane's step touches neither the flow nor the HMI's
    # masses) and costs a fifth of the CPU at these rates
    chain = _Chain(tmp_path, rate=OUTAGE_RATE, time_step=None)

    def wall(bag_time: float) -> float:
        return chain.epoch + bag_time / OUTAGE_RATE  # chain.epoch: known once the PLC is up
    recorder = _Recorder()
    bridge_levels: list[tuple[float, int]] = []  # (bag time seen, level)
    final: dict[str, float] = {}

    def level_now() -> int | None:
        got = recorder.samples.get("Health.plc_bridge_nodeLevel")
        return got[-1][1] if got else None

    async def during(client: Client, idx: int) -> None:
        await _until(lambda: time.time() > wall(OUTAGE[0]), wall(OUTAGE[0]) + 5, "mid-pour")
        killed = time.time()
        chain.sim.send_signal(signal.SIGTERM)
        chain.sim.wait(timeout=10)
        stopped = time.time() - killed
        # the PLC stays away until the bridge said so (the outage may then run past its 5 s)
        await _until(lambda: level_now() == STALE, wall(OUTAGE[1]) + 10, "the bridge to report STALE")
        print(f"plc-sim stopped {stopped:.2f} s after SIGTERM, the HMI showed the bridge STALE after "
              f"{time.time() - killed:.2f} s")
        bridge_levels.append((time.time() - chain.epoch, STALE))
        await _until(lambda: time.time() > wall(OUTAGE[1]), wall(OUTAGE[1]) + 5, "the outage's end")
        chain.sim = subprocess.Popen([*chain.sim_cmd, "--epoch", f"{chain.epoch:.6f}"], stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, text=True)
        assert chain.sim.stdout is not None
        # the bridge retries every reconnect_max_s (1 s) at most: reconnected within seconds of
        # the PLC serving again (which a loaded machine may take a while to start)
        serving = await asyncio.wait_for(asyncio.to_thread(chain.sim.stdout.readline), 90)
        assert "serving" in serving, serving
        served = time.time()
        await _until(lambda: level_now() in (OK, WARN), served + 15, f"the bridge to reconnect (PLC serving at {served:.3f}; levels {recorder.samples.get('Health.plc_bridge_nodeLevel')})")
        level = level_now()
        assert level is not None
        print(f"the HMI showed the bridge reconnected {time.time() - served:.2f} s after the PLC served again")
        bridge_levels.append((time.time() - chain.epoch, level))
        final["mean_error"] = await chain.mean_error_at_the_end(client, idx, wall(E2E_SPEC.knots_s[-1]) + 30)

    chain.shadow(recorder, ("PouredMass", "MeasuredHmMass", "Health.plc_bridge_nodeLevel"), during)

    m0 = chain.offline.initial_hm_mass
    worst, t = chain.poured_vs_offline(recorder)
    print(f"rate {OUTAGE_RATE:g} with a {(OUTAGE[1] - OUTAGE[0]) / OUTAGE_RATE:g} s PLC outage: HMI poured mass vs offline worst {worst / 1e3:.2f} t = "
          f"{100 * worst / m0:.2f} % of the charge over {t.size} samples; MeanWeightError "
          f"{final['mean_error']:.2f} % (offline {chain.offline.error.error_percent:.2f} %)")
    assert worst <= 0.01 * m0, f"HMI poured mass off the offline replay by {worst / 1e3:.2f} t"
    assert abs(final["mean_error"] - chain.offline.error.error_percent) < 1.0
    assert any(t < OUTAGE[0]) and any(t > OUTAGE[1] + 5)  # before and after the outage
    # nothing invented while the PLC was away: no load-cell-based value stamped inside the gap
    cells_t = np.array([s[0] - chain.epoch for s in recorder.samples["MeasuredHmMass"] if math.isfinite(s[1])])
    assert not np.any((cells_t > OUTAGE[0] + 0.5) & (cells_t < OUTAGE[1] - 0.5))
    assert np.any(cells_t > OUTAGE[1] + 5)
    assert [lvl for _, lvl in bridge_levels] == [STALE, OK], bridge_levels


def test_plc_sim_rate_6_carries_crane_time_charge_after_charge(tmp_path: Path) -> None:
    """plc-sim --rate 6 --loop plays a 50 s charge in 8.3 s of wall time, stamped in crane time,
    round after round (an empty ladle at 88 deg, then the next full one upright): the twin pours
    and compares as at rate 1 (the offline replay), no pour-rate alarm rises, and the HMI counts
    the finished charges, the second one's summary as good as the first."""
    rate = 6.0
    chain = _Chain(tmp_path, rate=rate, loop=True, spec=LOOP_SPEC)
    recorder = _Recorder()
    final: dict[str, Any] = {}
    end = LOOP_SPEC.knots_s[-1]
    round_s = end + 1.0  # crane time of a round of plc-sim --loop

    async def during(client: Client, idx: int) -> None:
        wall_end = chain.epoch + end / rate
        final["mean_error"] = await chain.mean_error_at_the_end(client, idx, wall_end + 30)
        final["wall_done"] = time.time() - chain.epoch

        def node(name: str) -> Any:
            return client.get_node(f"ns={idx};s=Crane1.{name}")
        # charge 2 is summarized once the third round's ladle is hooked (and weighed)
        deadline = chain.epoch + (2 * round_s + 10.0) / rate + 30.0
        while await node("ChargeCount").read_value() < 2:
            assert time.time() < deadline, "the HMI did not count two finished charges"
            await asyncio.sleep(0.2)
        for name in ("ChargeCount", "ChargeId", "ChargeState", "LastCharge.ChargeId", "LastCharge.InitialMass",
                     "LastCharge.MeanWeightError", "LastCharge.OptimumC", "LastCharge.Incomplete"):
            final[name] = await node(name).read_value()

    chain.shadow(recorder, ("PouredMass", "PourRate", "Alarms.PourRateHigh"), during)

    m0 = chain.offline.initial_hm_mass
    worst, t = chain.poured_vs_offline(recorder)
    rates = [v for _, v, _ in recorder.samples["PourRate"] if math.isfinite(v)]
    print(f"rate {rate:g}: the {end:.0f} s charge shadowed in {final['wall_done']:.1f} s of wall time; HMI poured mass vs "
          f"offline worst {worst / 1e3:.2f} t = {100 * worst / m0:.2f} % of the charge over {t.size} samples; "
          f"MeanWeightError {final['mean_error']:.2f} % (offline {chain.offline.error.error_percent:.2f} %); "
          f"max PourRate {max(rates):.0f} kg/s; after two rounds {final}")
    assert final["wall_done"] < end / rate + 15.0  # it did run fast
    assert t.max() > end - 5.0  # stamps in crane time: the bag's 50 s, not 12.5 s
    assert worst <= 0.01 * m0, f"HMI poured mass off the offline replay by {worst / 1e3:.2f} t"
    assert abs(final["mean_error"] - chain.offline.error.error_percent) < 1.0
    assert not any(v for _, v, _ in recorder.samples.get("Alarms.PourRateHigh", []))
    # the second round: a charge of its own, weighed again and compared from its own start
    # ChargeId: the third ladle once weighed (its summary of charge 2 may come first)
    assert final["ChargeCount"] >= 2 and final["LastCharge.ChargeId"] >= 2 and final["ChargeId"] >= 2
    assert final["LastCharge.InitialMass"] == pytest.approx(m0, rel=1e-6)  # every sample carried
    assert abs(final["LastCharge.MeanWeightError"] - chain.offline.error.error_percent) < 1.0
    assert abs(final["LastCharge.OptimumC"] - C) < 0.1 and final["LastCharge.Incomplete"] is False
    assert final["ChargeState"] in ("ladle hooked", "weighed", "pouring", "returned")


def _away_while_weighing(chain: _Chain, sim: subprocess.Popen[str], rate: float) -> subprocess.Popen[str]:
    """plc-sim lost 1 s into the round (the ladle upright, being weighed: killed, as a PLC cut off
    goes, with no shutdown that serves on meanwhile) and started again on the same epoch 6 s of the
    bag after it was gone: longer than the weighing window, whatever the machine's load."""
    def at(bag_time: float) -> None:
        while time.time() < chain.epoch + bag_time / rate:
            time.sleep(0.05)
    assert time.time() < chain.epoch + 1.0 / rate, "plc-sim came up after the round began"
    at(1.0)
    sim.kill()
    sim.wait(timeout=10)
    at(max(7.0, (time.time() - chain.epoch) * rate + 6.0))
    return subprocess.Popen([*chain.sim_cmd, "--epoch", f"{chain.epoch:.6f}"], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)


# 90 % at rate 1.5: the bridge's reconnect (up to about 2 s of wall time) is 3 s of the bag, less
# than the pour has left then (at rate 3 it would outlast it); its next round is not waited for
@pytest.mark.parametrize(("order", "poured", "rate"), [
    ("twin first", 0.1, 3.0), ("twin first", 0.5, 3.0), ("twin first", 0.9, 1.5), ("PLC first", None, 3.0),
    ("PLC away while weighing", None, 3.0)])
def test_the_twin_joins_a_charge_mid_pour_in_either_start_order(order: str, poured: float | None, rate: float,
                                                               tmp_path: Path) -> None:
    """plc-sim --loop, the first round already mid-pour when the twin first hears it: the PLC
    comes up at 10, 50 or 90 % of the pour with the twin waiting for it, or the PLC plays from 15 s
    into the round and the twin starts after it, or the PLC goes away 1 s into the round (the
    ladle upright, being weighed) for longer than the weighing window. Through the bridge, the
    graph and the HMI the first round's summary says the charge was joined mid-pour
    (LastCharge.JoinedMidCharge) with the HM left then, its error is what the twin saw (within the
    alarm limit), not a charge that looks whole; the next round is weighed upright and summarized
    clean, as the offline replay."""
    chain = _Chain(tmp_path, rate=rate, loop=True, spec=LOOP_SPEC)
    curve = chain.offline.curve  # the round ends before the ladle is poured out: % of what it pours
    poured_at = float(np.interp(poured or 0.0, curve.poured_mass / curve.poured_mass[-1], curve.time))
    summaries: list[dict[str, Any]] = []
    names = ("LastCharge.ChargeId", "LastCharge.JoinedMidCharge", "LastCharge.MeanWeightError",
             "LastCharge.InitialMass", "LastCharge.LadleId", "LastCharge.HeatId", "ChargeCount")
    graph = subprocess.Popen(chain.graph_cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    if order == "twin first":  # the graph up, its bridge trying the PLC every second
        asyncio.run(_graph_up_without_plc(chain, time.time() + 90.0))
    joined_at = {"twin first": poured_at, "PLC first": 15.0}.get(order, 1.0)
    start_in = START_DELAY if order == "PLC away while weighing" else -joined_at / rate
    sim = subprocess.Popen([*chain.sim_cmd, "--start-in", str(start_in)], stdout=subprocess.PIPE,
                           stderr=subprocess.DEVNULL, text=True)
    assert sim.stdout is not None
    line = sim.stdout.readline()
    chain.epoch = float(line.split("bag start at Unix time ")[1].split()[0])
    if order == "PLC away while weighing":
        sim = _away_while_weighing(chain, sim, rate)

    async def watch() -> None:
        client = await connect_trusted(chain.hmi_endpoint, chain.certs, time.time() + 90.0)
        try:
            idx = await client.get_namespace_index("urn:ladle-twin:hmi")

            def node(name: str) -> Any:
                return client.get_node(f"ns={idx};s=Crane1.{name}")
            # round 1 is summarized at round 2's hook, round 2 at round 3's
            deadline = chain.epoch + 3 * (LOOP_SPEC.knots_s[-1] + 1.0) / rate + 60.0
            while len(summaries) < (1 if poured == 0.9 else 2):
                assert time.time() < deadline, f"the HMI summarized {summaries}"
                count = await node("ChargeCount").read_value()
                if count > len(summaries):
                    summaries.append({n: await node(n).read_value() for n in names})
                await asyncio.sleep(0.2)
        finally:
            await client.disconnect()
    try:
        asyncio.run(watch())
    finally:
        _stop(sim, graph)
    print(f"{order}: joined at bag t = {joined_at:.1f} s (or later): {summaries}; "
          f"offline {chain.offline.error.error_percent:.2f} %")
    _check_joined(chain, order, poured, summaries)


async def _graph_up_without_plc(chain: _Chain, deadline: float) -> None:
    """Every node the HMI shows has reported, the bridge that the PLC is away."""
    client = await connect_trusted(chain.hmi_endpoint, chain.certs, deadline)
    try:
        idx = await client.get_namespace_index("urn:ladle-twin:hmi")
        messages = {node: client.get_node(f"ns={idx};s=Crane1.Health.{node}Message") for node in HEALTH_NODES}
        while True:
            said = {node: await variable.read_value() for node, variable in messages.items()}
            if all(m != INITIAL["text"] for m in said.values()) and said[PLC_BRIDGE_NODE].startswith("PLC away"):
                return
            assert time.time() < deadline, f"the graph did not come up: {said}"
            await asyncio.sleep(0.2)
    finally:
        await client.disconnect()


def _check_joined(chain: _Chain, order: str, poured: float | None, summaries: list[dict[str, Any]]) -> None:
    """The first round's summary flags the join and holds what the twin saw; the next is clean."""
    first = summaries[0]
    assert first["LastCharge.JoinedMidCharge"] is True
    # the ladle tracking's tag holds the ladle on the hooks: joined at any moment, the charge knows it
    assert (first["LastCharge.LadleId"], first["LastCharge.HeatId"]) == ("L12", "H26-0012")
    initial, poured_in_round = chain.offline.initial_hm_mass, float(chain.offline.curve.poured_mass[-1])
    if order == "PLC away while weighing":  # back before or as the pour began: about all of it
        assert first["LastCharge.InitialMass"] < 1.005 * initial
    else:  # the HM left then: at or after the join point (the bridge's reconnect), before the round ends
        hm_then = initial - (poured or 0.0) * poured_in_round
        assert initial - poured_in_round < first["LastCharge.InitialMass"] < min(hm_then + 0.01 * initial,
                                                                                 0.99 * initial)
    assert first["LastCharge.MeanWeightError"] < 5.0  # what it saw, within the alarm limit
    if poured == 0.9:
        return
    second = summaries[1]
    assert second["LastCharge.JoinedMidCharge"] is False
    assert second["LastCharge.InitialMass"] == pytest.approx(chain.offline.initial_hm_mass, rel=1e-6)
    assert abs(second["LastCharge.MeanWeightError"] - chain.offline.error.error_percent) < 1.0
