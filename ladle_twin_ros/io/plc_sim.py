"""A simulated crane PLC: an OPC UA server (asyncua) playing a bag's inputs as PLC tags in real
time, so the live chain plc-sim -> plc_bridge_node -> twin graph can be tried without a crane."""

from __future__ import annotations

import asyncio
import re
from pathlib import Path
from typing import Any

from asyncua import ua
from asyncua.server.server import Server

from ladle_twin_ros.io.charge import read_charge
from ladle_twin_ros.io.plc_tags import MESSAGE_FIELDS, PlcConfig

NAMESPACE_URI = "urn:ladle-twin:plc-sim"
_STRING_NODE = re.compile(r"^ns=(\d+);s=(.+)$")


def tag_events(bag: Path, config: PlcConfig) -> list[tuple[float, str, float]]:
    """(time from the first sample in s, node id, raw value), in time order."""
    record = read_charge(bag)
    by_field = {(t.message, t.field): t for t in config.tags}
    columns: dict[str, tuple[Any, tuple[Any, ...]]] = {
        "hoist_cmd": (record.hoist_time, tuple(record.hoist.T)),
        "load_cells": (record.cells_time, (record.main_hoist_kg, record.aux_hoist_kg)),
        "ladle_angle": (record.angle_time, (record.angle,)),
    }
    events: list[tuple[float, str, float]] = []
    for message, (times, values) in columns.items():
        for name, series in zip(MESSAGE_FIELDS[message], values, strict=True):
            tag = by_field.get((message, name))
            if tag is None:
                continue
            events += [(float(t), tag.node_id, tag.raw_for(float(v)))
                       for t, v in zip(times, series, strict=True)]
    if not events:
        raise ValueError("none of the bag's inputs has a tag in the PLC config")
    start = min(e[0] for e in events)
    return sorted(((t - start, n, v) for t, n, v in events), key=lambda e: e[0])


async def run_plc_sim(bag: Path, config: PlcConfig, endpoint: str | None = None, rate: float = 1.0,
                      loop: bool = False, started: asyncio.Event | None = None) -> None:
    events = tag_events(bag, config)
    server = Server()
    await server.init()
    server.set_endpoint(endpoint or config.endpoint)
    server.set_server_name("ladle_twin plc-sim")
    server.set_security_policy([ua.SecurityPolicyType.NoSecurity])
    idx = await server.register_namespace(NAMESPACE_URI)
    crane = await server.nodes.objects.add_object(idx, "CranePLC")
    variables = {}
    for tag in config.tags:
        match = _STRING_NODE.match(tag.node_id)
        if match is None or int(match.group(1)) != idx:
            raise ValueError(f"plc-sim serves string NodeIds in ns={idx} only, got {tag.node_id}")
        ua_node = ua.NodeId(ua.String(match.group(2)), ua.Int16(idx))
        variables[tag.node_id] = await crane.add_variable(ua_node, match.group(2), 0.0)
    async with server:
        if started is not None:
            started.set()
        while True:
            t0 = asyncio.get_running_loop().time()
            for t, node_id, raw in events:
                delay = t0 + t / rate - asyncio.get_running_loop().time()
                if delay > 0:
                    await asyncio.sleep(delay)
                await variables[node_id].write_value(raw)
            if not loop:
                break
