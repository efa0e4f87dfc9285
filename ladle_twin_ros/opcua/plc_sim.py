"""A simulated crane PLC: an OPC UA server (asyncua) playing a bag's inputs as PLC tags in real
time, so the live chain plc-sim -> plc_bridge_node -> twin graph can be tried without a crane.

Every sample carries crane time as its SourceTimestamp: ``epoch`` + its time in the bag. A
``rate`` other than 1 only compresses (or stretches) the wall-clock schedule on which the
samples are written; the crane the twin sees moves as it did in the bag.

By default the simulated PLC is open (None policy, anonymous); with a
:class:`~ladle_twin_ros.opcua.security.ServerSecurity` (``plc-sim --security FILE``) it serves
Basic256Sha256 Sign and/or SignAndEncrypt to trusted clients, with users and passwords, as a
secured crane PLC does."""

from __future__ import annotations

import asyncio
import re
import time
from collections.abc import Callable
from typing import Any

from asyncua import ua
from asyncua.server.server import Server
from asyncua.ua.status_codes import StatusCodes

from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.io.charge import ChargeRecord
from ladle_twin_ros.opcua.certs import application_uri
from ladle_twin_ros.opcua.deadband import use_conformant_deadbands
from ladle_twin_ros.opcua.hmi_server import utc_datetime
from ladle_twin_ros.opcua.plc_tags import LADLE_ID, MESSAGE_FIELDS, PlcConfig, TagValue
from ladle_twin_ros.opcua.security import ServerSecurity, secure_server, start_server

NAMESPACE_URI = "urn:ladle-twin:plc-sim"
_STRING_NODE = re.compile(r"^ns=(\d+);s=(.+)$")


TagEvent = tuple[float, str, TagValue]  # (time from the first sample s, node id, raw value)


def tag_events(record: ChargeRecord, config: PlcConfig, tag_skew: float = 0.0) -> list[TagEvent]:
    """(time from the first sample in s, node id, raw value), in time order. ``tag_skew`` (s): the
    k-th field of a message is sampled (and stamped) k * ``tag_skew`` after the first, as a PLC
    that stamps each tag when it reads it. The ladle tracking's identities set the text tags."""
    by_field = {(t.message, t.field): t for t in config.tags}
    columns: dict[str, tuple[Any, tuple[Any, ...]]] = {
        "hoist_cmd": (record.hoist_time, tuple(record.hoist.T)),
        "load_cells": (record.cells_time, (record.main_hoist_kg, record.aux_hoist_kg)),
        "ladle_angle": (record.angle_time, (record.angle,)),
        LADLE_ID: ([t for t, _ in record.identities], ([i.ladle_id for _, i in record.identities],
                                                       [i.heat_id for _, i in record.identities])),
    }
    events: list[TagEvent] = []
    for message, (times, values) in columns.items():
        for k, (name, series) in enumerate(zip(MESSAGE_FIELDS[message], values, strict=True)):
            tag = by_field.get((message, name))
            if tag is None:
                continue
            events += [(float(t) + k * tag_skew, tag.node_id, tag.raw_for(v if tag.text else float(v)))
                       for t, v in zip(times, series, strict=True)]
    if not events:
        raise InputError("none of the bag's inputs has a tag in the PLC config")
    start = min(e[0] for e in events)
    return sorted(((t - start, n, v) for t, n, v in events), key=lambda e: e[0])


async def run_plc_sim(events: list[TagEvent], config: PlcConfig, endpoint: str | None = None,
                      rate: float = 1.0, loop: bool = False, started: asyncio.Event | None = None,
                      epoch: float | None = None, hold: float = 5.0,
                      security: ServerSecurity | None = None, start_in: float = 0.0,
                      announce: Callable[[float], None] | None = None) -> None:
    """Serve the tags and write the :func:`tag_events` on a wall-clock schedule: the sample at
    ``t`` s from the bag's start is due at ``epoch + t / rate`` (Unix time) and carries crane
    time, ``epoch + t``, as its SourceTimestamp. ``epoch`` defaults to ``start_in`` s after the
    server is up (``announce`` is told the epoch then); a PLC restarted with
    the same ``epoch`` skips what fell due before it started, as a real crane would have moved
    on; a sample it is late with while serving is written late. Looping, each round starts 1 s
    of crane time after the last. After the last sample the server stays up ``hold`` s.
    ``security`` defaults to an open server (None, anonymous)."""
    use_conformant_deadbands()
    server = Server()
    await server.init()
    server.set_endpoint(endpoint or config.endpoint)
    server.set_server_name("ladle_twin plc-sim")
    security = security or ServerSecurity(policies=("None",), allow_anonymous=True)
    if security.certificate is not None:
        await server.set_application_uri(application_uri(security.certificate))
    await secure_server(server, security)
    idx = await server.register_namespace(NAMESPACE_URI)
    crane = await server.nodes.objects.add_object(idx, "CranePLC")
    variables = {}
    for tag in config.tags:
        match = _STRING_NODE.match(tag.node_id)
        if match is None or int(match.group(1)) != idx:
            raise InputError(f"plc-sim serves string NodeIds in ns={idx} only, got {tag.node_id}")
        ua_node = ua.NodeId(ua.String(match.group(2)), ua.Int16(idx))
        variable = await crane.add_variable(ua_node, match.group(2), ua.Variant("", ua.VariantType.String)
                                            if tag.text else 0.0)
        # no value before the bag's first sample (a bridge must not take a made-up zero)
        waiting = ua.StatusCode(ua.UInt32(StatusCodes.BadWaitingForInitialData))
        await variable.write_value(ua.DataValue(StatusCode=waiting))
        variables[tag.node_id] = variable
    duration = events[-1][0]
    await start_server(server)
    try:
        if started is not None:
            started.set()
        serving_since = time.time()
        start = serving_since + start_in if epoch is None else epoch
        if announce is not None:
            announce(start)
        crane_start = start
        # a text tag (the ladle tracking's) is a state a PLC holds: the last value written before
        # this one started is there from the start, with its stamp
        text = {tag.node_id for tag in config.tags if tag.text}
        held = {node_id: (t, raw) for t, node_id, raw in events
                if node_id in text and start + t / rate < serving_since - 0.5}
        for node_id, (t, raw) in held.items():
            await variables[node_id].write_value(ua.DataValue(ua.Variant(raw, ua.VariantType.String),
                                                              SourceTimestamp=utc_datetime(crane_start + t)))
        while True:
            for t, node_id, raw in events:
                due = start + t / rate
                if due < serving_since - 0.5:
                    continue  # fell due while this PLC was away
                # A sample this process is late with (a loaded machine) is still written, late,
                # with its own stamp: a scan is never lost to the simulator's own stall
                delay = due - time.time()
                if delay > 0:
                    await asyncio.sleep(delay)
                await variables[node_id].write_value(ua.DataValue(
                    ua.Variant(raw, ua.VariantType.String if isinstance(raw, str) else ua.VariantType.Double),
                    SourceTimestamp=utc_datetime(crane_start + t)))
            if not loop:
                break
            start += (duration + 1.0) / rate
            crane_start += duration + 1.0
        # a PLC does not vanish with its last sample: serve the last values a while, so clients
        # get that sample too, and see the end of data rather than a lost connection
        await asyncio.sleep(hold)
    finally:
        await server.stop()
