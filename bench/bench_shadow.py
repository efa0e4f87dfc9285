"""Latency from a PLC tag change to the HMI variable update, against a bare OPC UA round trip.

One run, the same tag writes for both: an asyncua server stands for the crane PLC and changes
the main-hoist load-cell tag at 20 Hz (N updates, default 1200). Measured per update, from the
write to the client's data-change notification:
  - shadow chain: PLC -> plc_bridge_node (OPC UA client) -> crane/load_cells over DDS ->
    hmi_server_node -> OPC UA client of Crane1.MainHoistLoad;
  - baseline: an asyncua client subscribed to the PLC tag itself (bare client <- server).
Both clients subscribe with the bridge's publishing interval (20 ms); security None with
anonymous access on loopback for both, so the difference is the twin's own path.

    python bench/bench_shadow.py [N]
"""

from __future__ import annotations

import asyncio
import math
import socket
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from asyncua import Client, ua
from asyncua.server.server import Server

from ladle_twin_ros.launcher import Launcher
from ladle_twin_ros.resources import config_path

RATE_HZ = 20.0
PUBLISHING_MS = 20
MAIN_TAG, AUX_TAG = "Crane.MainHoist.Load_t", "Crane.AuxHoist.Load_t"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class _Arrivals:
    def __init__(self, to_key: Any) -> None:
        self.to_key = to_key
        self.at: dict[int, float] = {}

    def datachange_notification(self, node: Any, val: Any, data: Any) -> None:
        if isinstance(val, float) and math.isfinite(val):
            self.at.setdefault(self.to_key(val), time.perf_counter())


def _summary(name: str, latencies: np.ndarray) -> str:
    ms = latencies * 1e3
    return (f"{name}: median {np.median(ms):7.2f} ms, p99 {np.percentile(ms, 99):7.2f} ms, "
            f"max {ms.max():7.2f} ms over {ms.size} updates")


async def main(n: int, folder: Path) -> None:
    plc_endpoint = f"opc.tcp://127.0.0.1:{_free_port()}/bench/plc"
    hmi_endpoint = f"opc.tcp://127.0.0.1:{_free_port()}/bench/hmi"
    plc_tree = yaml.safe_load(config_path("plc_reference.yaml").read_text())
    plc_tree.update(endpoint=plc_endpoint, timestamps="receive")
    plc_tree["tags"] = [t for t in plc_tree["tags"] if t["message"] == "load_cells"]
    (folder / "plc.yaml").write_text(yaml.safe_dump(plc_tree))
    hmi_tree = yaml.safe_load(config_path("hmi_reference.yaml").read_text())
    hmi_tree.update(endpoint=hmi_endpoint, crane="Crane1")
    hmi_tree["security"] = {"policies": ["None"], "allow_anonymous": True}
    (folder / "hmi.yaml").write_text(yaml.safe_dump(hmi_tree))

    plc = Server()
    await plc.init()
    plc.set_endpoint(plc_endpoint)
    plc.set_security_policy([ua.SecurityPolicyType.NoSecurity])
    idx = await plc.register_namespace("urn:bench:plc")
    assert idx == 2, "the tag map names ns=2"
    crane = await plc.nodes.objects.add_object(idx, "CranePLC")
    main = await crane.add_variable(ua.NodeId(ua.String(MAIN_TAG), ua.Int16(idx)), MAIN_TAG, 400.0)
    aux = await crane.add_variable(ua.NodeId(ua.String(AUX_TAG), ua.Int16(idx)), AUX_TAG, 30.0)
    ns = f"/bench_{int(time.time())}"
    launcher = Launcher(config_path("twin.yaml"), namespace=ns, nodes=("plc_bridge_node", "hmi_server_node"),
                        overrides={"plc_bridge_node": {"plc_config": str(folder / "plc.yaml")},
                                   "hmi_server_node": {"hmi_config": str(folder / "hmi.yaml")}},
                        log_dir=folder / "logs")
    async with plc:
        launcher.start()
        try:
            def key_t(v: float) -> int:
                return round((v - 400.0) * 1000.0)  # tag in t, k-th update = 400 t + k kg

            def key_kg(v: float) -> int:
                return round(v - 400000.0)

            bare, chain = _Arrivals(key_t), _Arrivals(key_kg)
            baseline = Client(plc_endpoint)
            await baseline.connect()
            await (await baseline.create_subscription(PUBLISHING_MS, bare)).subscribe_data_change(
                baseline.get_node(main.nodeid))
            hmi = Client(hmi_endpoint)
            for _ in range(120):
                try:
                    await hmi.connect()
                    break
                except (OSError, TimeoutError):
                    await asyncio.sleep(0.5)
            hmi_idx = await hmi.get_namespace_index("urn:ladle-twin:hmi")
            await (await hmi.create_subscription(PUBLISHING_MS, chain)).subscribe_data_change(
                hmi.get_node(f"ns={hmi_idx};s=Crane1.MainHoistLoad"))
            # warm up until the chain delivers (bridge connected, DDS matched)
            written: dict[int, float] = {}
            k, period = 0, 1.0 / RATE_HZ
            next_due = time.perf_counter()
            warm_until = time.perf_counter() + 120.0
            started = None
            while True:
                now = time.perf_counter()
                if now < next_due:
                    await asyncio.sleep(next_due - now)
                k += 1
                written[k] = time.perf_counter()
                await main.write_value(400.0 + k * 1e-3)
                if k == 1:
                    await aux.write_value(30.0)
                next_due += period
                if started is None:
                    if chain.at:
                        started = k
                    elif time.perf_counter() > warm_until:
                        raise SystemExit("the shadow chain delivered nothing within 120 s")
                elif k >= started + n:
                    break
            await asyncio.sleep(2.0)
            await baseline.disconnect()
            await hmi.disconnect()
        finally:
            launcher.stop()
    assert started is not None
    keys = [j for j in range(started + 1, started + n + 1)]
    lost = {name: sum(j not in arr.at for j in keys) for name, arr in (("bare", bare), ("chain", chain))}
    lat_bare = np.array([bare.at[j] - written[j] for j in keys if j in bare.at])
    lat_chain = np.array([chain.at[j] - written[j] for j in keys if j in chain.at])
    print(f"{n} tag changes at {RATE_HZ:g} Hz, subscriptions at {PUBLISHING_MS} ms publishing interval")
    print(_summary("bare asyncua client <- server      ", lat_bare))
    print(_summary("PLC -> bridge -> DDS -> HMI -> client", lat_chain))
    print(f"ratio chain / bare: median {np.median(lat_chain) / np.median(lat_bare):.2f}, "
          f"p99 {np.percentile(lat_chain, 99) / np.percentile(lat_bare, 99):.2f}; updates not seen: {lost}")


if __name__ == "__main__":
    count = int(sys.argv[1]) if len(sys.argv) > 1 else 1200
    with tempfile.TemporaryDirectory() as tmp:
        asyncio.run(main(count, Path(tmp)))
