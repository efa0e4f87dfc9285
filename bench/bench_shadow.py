"""Latency from a PLC tag change to the HMI variable update, against a bare OPC UA round trip.

One run, the same tag writes for both: an asyncua server stands for the crane PLC and changes
both load-cell tags at 20 Hz, one SourceTimestamp per sample (N updates, default 1200). Measured per update, from the
write to the client's data-change notification:
  - shadow chain: PLC -> plc_bridge_node (OPC UA client) -> crane/load_cells over DDS ->
    hmi_server_node -> OPC UA client of Crane1.MainHoistLoad; split per hop by the HMI value's
    timestamps (one clock, this host's): SourceTimestamp = the load-cell message's stamp, taken by
    the bridge when the PLC's data change reached it (``timestamps: receive``), ServerTimestamp =
    when the HMI server wrote the value;
  - baseline: an asyncua client subscribed to the PLC tag itself (bare client <- server).
The HMI client and the baseline subscribe at the client publishing interval, the bridge at the
PLC config's (``publishing_interval_ms``); security None with anonymous access on loopback for all,
so the difference is the twin's own path. Target: the chain's p99 < 20 ms, no update lost.

    python bench/bench_shadow.py [N] [--client-publishing-ms MS] [--plc-publishing-ms MS]
"""

from __future__ import annotations

import argparse
import asyncio
import math
import socket
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from asyncua import ua
from asyncua.client.client import Client
from asyncua.server.server import Server

from ladle_twin_ros.graph.launcher import Launcher
from ladle_twin_ros.opcua.hmi_server import utc_datetime
from ladle_twin_ros.resources import config_path

RATE_HZ = 20.0
TARGET_P99_MS = 20.0
MAIN_TAG, AUX_TAG = "Crane.MainHoist.Load_t", "Crane.AuxHoist.Load_t"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class _Arrivals:
    """Per update key: (arrival, SourceTimestamp, ServerTimestamp), Unix time in s."""

    def __init__(self, to_key: Any) -> None:
        self.to_key = to_key
        self.at: dict[int, tuple[float, float, float]] = {}

    def datachange_notification(self, node: Any, val: Any, data: Any) -> None:
        if isinstance(val, float) and math.isfinite(val):
            value = data.monitored_item.Value
            source, server = (t.timestamp() if t is not None else math.nan
                              for t in (value.SourceTimestamp, value.ServerTimestamp))
            self.at.setdefault(self.to_key(val), (time.time(), source, server))


def _summary(name: str, latencies: np.ndarray) -> str:
    ms = latencies * 1e3
    return (f"{name}: median {np.median(ms):7.2f} ms, p99 {np.percentile(ms, 99):7.2f} ms, "
            f"max {ms.max():7.2f} ms over {ms.size} updates")


async def main(n: int, folder: Path, client_ms: float, plc_ms: float) -> None:  # noqa: PLR0915 (one scenario, start to end)
    plc_endpoint = f"opc.tcp://127.0.0.1:{_free_port()}/bench/plc"
    hmi_endpoint = f"opc.tcp://127.0.0.1:{_free_port()}/bench/hmi"
    plc_tree = yaml.safe_load(config_path("plc_reference.yaml").read_text())
    plc_tree.update(endpoint=plc_endpoint, timestamps="receive", publishing_interval_ms=plc_ms)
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
            await (await baseline.create_subscription(client_ms, bare)).subscribe_data_change(
                baseline.get_node(main.nodeid))
            hmi = Client(hmi_endpoint)
            for _ in range(120):
                try:
                    await hmi.connect()
                    break
                except (OSError, TimeoutError):
                    await asyncio.sleep(0.5)
            hmi_idx = await hmi.get_namespace_index("urn:ladle-twin:hmi")
            await (await hmi.create_subscription(client_ms, chain)).subscribe_data_change(
                hmi.get_node(f"ns={hmi_idx};s=Crane1.MainHoistLoad"))
            # warm up until the chain delivers (bridge connected, DDS matched)
            written: dict[int, float] = {}
            k, period = 0, 1.0 / RATE_HZ
            next_due = time.time()
            warm_until = time.time() + 120.0
            started = None
            while True:
                now = time.time()
                if now < next_due:
                    await asyncio.sleep(next_due - now)
                k += 1
                written[k] = time.time()
                # both load cells of one PLC sample, one SourceTimestamp (as a PLC stamps a cycle)
                stamp = utc_datetime(written[k])
                await main.write_value(ua.DataValue(ua.Variant(400.0 + k * 1e-3, ua.VariantType.Double),
                                                    SourceTimestamp=stamp))
                await aux.write_value(ua.DataValue(ua.Variant(30.0 + k * 1e-6, ua.VariantType.Double),
                                                   SourceTimestamp=stamp))
                next_due += period
                if started is None:
                    if chain.at:
                        started = k
                    elif time.time() > warm_until:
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
    lat_bare = np.array([bare.at[j][0] - written[j] for j in keys if j in bare.at])
    seen = [(written[j], *chain.at[j]) for j in keys if j in chain.at]
    wrote, arrived, source, served = (np.array(c) for c in zip(*seen, strict=True))
    lat_chain = arrived - wrote
    print(f"{n} tag changes at {RATE_HZ:g} Hz; the bridge subscribes at {plc_ms:g} ms publishing interval, "
          f"the HMI client and the bare client at {client_ms:g} ms")
    print(_summary("bare asyncua client <- server          ", lat_bare))
    print(_summary("PLC -> bridge -> DDS -> HMI -> client   ", lat_chain))
    print(_summary("  PLC -> bridge (its stamp)            ", source - wrote))
    print(_summary("  bridge -> DDS -> HMI node (its write)", served - source))
    print(_summary("  HMI node -> client                   ", arrived - served))
    p99 = float(np.percentile(lat_chain, 99)) * 1e3
    print(f"ratio chain / bare: median {np.median(lat_chain) / np.median(lat_bare):.2f}, "
          f"p99 {np.percentile(lat_chain, 99) / np.percentile(lat_bare, 99):.2f}; updates not seen: {lost}")
    met = p99 < TARGET_P99_MS and not lost["chain"]
    print(f"target p99 < {TARGET_P99_MS:g} ms, none lost: {'met' if met else 'MISSED'} (p99 {p99:.2f} ms, "
          f"{lost['chain']} lost)")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("n", nargs="?", type=int, default=1200)
    parser.add_argument("--client-publishing-ms", type=float, default=5.0,
                        help="the HMI client's and the bare client's publishing interval (default 5)")
    parser.add_argument("--plc-publishing-ms", type=float, default=None,
                        help="the bridge's (default: config/plc_reference.yaml's publishing_interval_ms)")
    args = parser.parse_args()
    plc_default = yaml.safe_load(config_path("plc_reference.yaml").read_text())["publishing_interval_ms"]
    with tempfile.TemporaryDirectory() as tmp:
        asyncio.run(main(args.n, Path(tmp), args.client_publishing_ms,
                         args.plc_publishing_ms if args.plc_publishing_ms is not None else float(plc_default)))
