"""A recorded charge read from a bag: tilt samples, load cells and hoist commands."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ladle_twin_ros.core.comparison import load_cell_tare, measured_hm_mass
from ladle_twin_ros.core.ladles import UNKNOWN_LADLE, IdentityLog, LadleIdentity
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.io.bag import BagError, BagMessage, bag_topics, read_messages
from ladle_twin_ros.io.stamps import stamp_seconds
from ladle_twin_ros.topics import (
    ANGLE_TOPIC,
    CELLS_TOPIC,
    HOIST_TOPIC,
    INPUT_FIELDS,
    INPUT_TOPICS,
    LADLE_ID_FIELDS,
    LADLE_ID_TOPIC,
    NUMERIC_FIELDS,
    normalize_namespace,
    resolve_topic,
)

FloatArray = NDArray[np.float64]


@dataclass
class ChargeRecord:
    angle_time: FloatArray
    angle: FloatArray
    cells_time: FloatArray
    main_hoist_kg: FloatArray
    aux_hoist_kg: FloatArray
    hoist_time: FloatArray
    hoist: FloatArray  # columns: main_hoist_rpm, aux_hoist_rpm, main_trolley_speed, aux_trolley_speed
    rejected: dict[str, int] = field(default_factory=dict)
    # kg, the HM left at the first sample of a charge the twin joined mid-pour (None: weigh it)
    joined_hm_mass: float | None = None
    # the plant's ladle tracking (crane/ladle_id), every identity of the bag: a charge's is picked
    # from them by stamps (core.ladles), so a charge's part shares them all (read only)
    identities: IdentityLog = field(default_factory=lambda: IdentityLog(kept=None))
    ladle: LadleIdentity = UNKNOWN_LADLE  # a charge's part: the identity it took

    def measured_hm(self, plant: Plant) -> FloatArray:
        """The hot metal the load cells weigh at each of their samples, kg (:func:`~ladle_twin_ros.
        core.comparison.measured_hm_mass` of each)."""
        bad = ~(np.isfinite(self.main_hoist_kg) & np.isfinite(self.aux_hoist_kg))
        if bad.any():
            k = int(np.argmax(bad))
            measured_hm_mass(float(self.main_hoist_kg[k]), float(self.aux_hoist_kg[k]), plant)  # says which
        return np.asarray(self.main_hoist_kg + self.aux_hoist_kg - load_cell_tare(plant), dtype=np.float64)

    def between(self, start: float, end: float) -> ChargeRecord:
        """The samples stamped in [start, end) (one charge of a shift), as a record of their own."""
        angle = (self.angle_time >= start) & (self.angle_time < end)
        cells = (self.cells_time >= start) & (self.cells_time < end)
        hoist = (self.hoist_time >= start) & (self.hoist_time < end)
        return ChargeRecord(self.angle_time[angle], self.angle[angle], self.cells_time[cells],
                            self.main_hoist_kg[cells], self.aux_hoist_kg[cells], self.hoist_time[hoist],
                            self.hoist[hoist], dict(self.rejected), identities=self.identities,
                            ladle=self.ladle)


def match_input_topics(topics: dict[str, str], namespace: str = "") -> dict[str, str]:
    """Bag topic -> contract topic for the twin's inputs among ``topics``.

    Inputs are found by their resolved name in ``namespace`` (``/crane/load_cells``, or
    ``/crane2/crane/load_cells`` for ``/crane2``), as ROS 2 recorders store them; without a
    namespace the relative names of this project's older bags (``crane/load_cells``) match too.
    """
    ns = normalize_namespace(namespace)
    matched: dict[str, str] = {}
    for topic in (*INPUT_TOPICS, LADLE_ID_TOPIC):
        for candidate in (resolve_topic(topic, ns), *((topic,) if ns == "/" else ())):
            if candidate in topics:
                matched[candidate] = topic
                break
    return matched


def _input_namespace(topic: str) -> str | None:
    """``/crane2/crane/load_cells`` -> ``/crane2``; None for a topic that is no input."""
    for suffix in INPUT_TOPICS:
        if topic.endswith("/" + suffix):
            return topic[: -len(suffix) - 1] or "/"
    return None


def _no_inputs(path: Path, topics: dict[str, str], namespace: str) -> str:
    needed = ", ".join(resolve_topic(t, namespace) for t in INPUT_TOPICS)
    has = ", ".join(f"{t} ({typ})" for t, typ in sorted(topics.items())) or "no topics at all"
    elsewhere = sorted({ns for t in topics if (ns := _input_namespace(t)) not in (None, namespace)})
    hint = ""
    if elsewhere:
        hint = (f"; its inputs are under --namespace {elsewhere[0]}" if elsewhere[0] != "/"
                else "; its inputs are in the root namespace (no --namespace)")
    return f"{path}: none of the twin's inputs in this bag: it needs {needed}; it has {has}{hint}"


def read_inputs(path: Path, namespace: str = "") -> list[tuple[str, BagMessage]]:
    """The bag's input messages in log-time order, each with its contract topic (relative).

    Raises BagError naming what is needed and what the bag has when none is found.
    """
    topics = bag_topics(path)
    matched = match_input_topics(topics, namespace)
    if not set(matched.values()) - {LADLE_ID_TOPIC}:
        raise BagError(_no_inputs(path, topics, normalize_namespace(namespace)))
    return [(matched[item.topic], item) for item in read_messages(path, set(matched))]


def ladle_identity(item: BagMessage) -> LadleIdentity:
    """A crane/ladle_id message's identity (any definition with the contract's string fields);
    raises BagError for one without them, InputError for ids that cannot be one."""
    missing = [name for name in LADLE_ID_FIELDS if not hasattr(item.message, name)]
    if missing:
        raise BagError(f"{item.topic}: the bag's {item.msgtype} has no field {', '.join(map(repr, missing))} "
                       f"of {LADLE_ID_TOPIC} {LADLE_ID_FIELDS}")
    return LadleIdentity(*(str(getattr(item.message, name)) for name in LADLE_ID_FIELDS))


def input_values(topic: str, item: BagMessage) -> tuple[float, ...]:
    """The contract's numeric fields of an input message, from whatever definition the bag used
    (which must have every field of the contract, the angle's ``source`` too)."""
    missing = [name for name in INPUT_FIELDS[topic] if not hasattr(item.message, name)]
    if missing:
        raise BagError(f"{item.topic}: the bag's {item.msgtype} has no field {', '.join(map(repr, missing))} "
                       f"of {topic} {INPUT_FIELDS[topic]}")
    return tuple(float(getattr(item.message, name)) for name in NUMERIC_FIELDS[topic])


def message_stamp(item: BagMessage) -> float:
    """The header stamp (s), or the log time for messages stamped zero or without a header."""
    header = getattr(item.message, "header", None)
    if header is None or (header.stamp.sec == 0 and header.stamp.nanosec == 0):
        return item.stamp_ns * 1e-9
    return stamp_seconds(header.stamp)


def read_charge(path: Path, namespace: str = "") -> ChargeRecord:
    """Read the input topics of a charge (see :func:`charge_record`)."""
    return charge_record(read_inputs(path, namespace), path, namespace)


def charge_record(inputs: list[tuple[str, BagMessage]], path: Path, namespace: str = "") -> ChargeRecord:
    """The charge in a bag's ``inputs``; non-finite values are dropped and counted.

    Out-of-order stamps are kept here (sorted later by the consumers that need
    monotonic time) but counted; the tilt cleaner rejects them for the flow model.
    """
    rejected: Counter[str] = Counter()
    angles: list[tuple[float, float]] = []
    cells: list[tuple[float, float, float]] = []
    hoist: list[tuple[float, float, float, float, float]] = []
    last: dict[str, float] = {}
    identities = IdentityLog(kept=None)
    for topic, item in inputs:
        t = message_stamp(item)
        if topic == LADLE_ID_TOPIC:  # by stamp, any order
            try:
                identities.add(t, ladle_identity(item))
            except InputError:
                rejected[f"{topic}:bad_ladle_id"] += 1
            continue
        if topic in last and t < last[topic]:
            rejected[f"{topic}:time_backwards"] += 1
            continue
        values = input_values(topic, item)
        if not all(math.isfinite(v) for v in values):
            rejected[f"{topic}:non_finite"] += 1
            continue
        last[topic] = t
        if topic == ANGLE_TOPIC:
            angles.append((t, values[0]))
        elif topic == CELLS_TOPIC:
            cells.append((t, values[0], values[1]))
        else:
            hoist.append((t, *values))  # type: ignore[arg-type]
    if len(angles) < 2 and len(hoist) < 2:
        raise BagError(f"{path}: no charge in this bag: fewer than 2 usable samples on both "
                       f"{resolve_topic(ANGLE_TOPIC, namespace)} and {resolve_topic(HOIST_TOPIC, namespace)}"
                       + (f" (dropped: {dict(rejected)})" if rejected else ""))
    a = np.array(angles, dtype=float).reshape(-1, 2)
    c = np.array(cells, dtype=float).reshape(-1, 3)
    h = np.array(hoist, dtype=float).reshape(-1, 5)
    return ChargeRecord(a[:, 0], a[:, 1], c[:, 0], c[:, 1], c[:, 2], h[:, 0], h[:, 1:], dict(rejected),
                        identities=identities)


def check_replayable(record: ChargeRecord, mode: str, path: Path, namespace: str = "") -> None:
    """The inputs a replay in ``mode`` needs: at least 2 usable tilt samples (angle mode) or hoist
    commands (hoist mode), and load cells to weigh the charge and compare with."""
    needs = {"angle": (ANGLE_TOPIC, record.angle_time.size), "hoist": (HOIST_TOPIC, record.hoist_time.size),
             "cells": (CELLS_TOPIC, record.cells_time.size)}
    for key in (mode, "cells"):
        topic, count = needs[key]
        if count < 2:
            dropped = {k: v for k, v in record.rejected.items() if k.startswith(topic)}
            raise BagError(f"{path}: {mode} mode needs at least 2 usable samples on "
                           f"{resolve_topic(topic, namespace)}, the bag has {count}"
                           + (f" (dropped: {dropped})" if dropped else ""))
