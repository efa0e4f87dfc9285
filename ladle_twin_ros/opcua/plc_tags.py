"""PLC tag map (OPC UA NodeId -> input message field) and the assembly of input messages
from tag updates, ROS-free. Used by plc_bridge_node and `ladle-twin plc-sim`.

The inputs' numbers are numeric tags; the plant's ladle tracking (``ladle_id``: ``ladle_id`` and,
optional, ``heat_id``) are text tags (OPC UA String) holding the ladle on the hooks now.

A message is only emitted once every one of its fields has been received since the
(re)connection: the bridge never publishes a value it did not receive (no zero-filling).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, cast, get_args

from ladle_twin_ros.core.ladles import LadleIdentity
from ladle_twin_ros.core.validation import InputError, non_negative, yaml_mapping
from ladle_twin_ros.opcua.security import check_security_paths, config_file_path
from ladle_twin_ros.topics import INPUT_TOPICS, LADLE_ID_FIELDS, LADLE_ID_TOPIC, NUMERIC_FIELDS

# the PLC config's message names (the input topics' last part) -> the fields tags may fill (an
# angle's source is the config's angle_source, not a tag)
MESSAGE_TOPICS: dict[str, str] = {topic.rpartition("/")[2]: topic
                                  for topic in (*INPUT_TOPICS, LADLE_ID_TOPIC)}
LADLE_ID = LADLE_ID_TOPIC.rpartition("/")[2]  # its text tags' message
MESSAGE_FIELDS: dict[str, tuple[str, ...]] = {
    **{name: NUMERIC_FIELDS[topic] for name, topic in MESSAGE_TOPICS.items() if topic in INPUT_TOPICS},
    LADLE_ID: LADLE_ID_FIELDS}
OPTIONAL_FIELDS = {LADLE_ID: ("heat_id",)}  # a message's fields that need no tag (then "")
TagValue = float | str


class BadTagValueError(ValueError):
    """A tag value the bridge drops: ``kind`` (counted per kind on /diagnostics) and detail."""

    def __init__(self, kind: str, detail: str) -> None:
        super().__init__(f"{kind}: {detail}")
        self.kind = kind
        self.detail = detail


@dataclass(frozen=True)
class TagSpec:
    node_id: str
    message: str
    field: str
    scale: float = 1.0  # value = raw * scale + offset, in the message's units
    offset: float = 0.0
    minimum: float = -math.inf  # after conversion; outside -> dropped and counted
    maximum: float = math.inf

    @property
    def text(self) -> bool:
        """A text tag (OPC UA String): the ladle tracking's."""
        return self.message == LADLE_ID

    def convert(self, raw: Any) -> TagValue:
        """The message value for a raw tag value; :class:`BadTagValueError` says what is wrong."""
        if self.text:
            if not isinstance(raw, str):
                raise BadTagValueError("wrong_type",
                                       f"{self.node_id} gave {type(raw).__name__} {raw!r}, not text")
            try:
                return getattr(LadleIdentity(**{self.field: raw}), self.field)  # type: ignore[no-any-return]
            except InputError as exc:
                raise BadTagValueError("bad_ladle_id", f"{self.node_id}: {exc}") from None
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise BadTagValueError("wrong_type", f"{self.node_id} gave {type(raw).__name__} {raw!r}")
        value = float(raw) * self.scale + self.offset
        if not math.isfinite(value):
            raise BadTagValueError("non_finite", f"{self.node_id} gave {raw!r}")
        if not self.minimum <= value <= self.maximum:
            raise BadTagValueError("out_of_range",
                              f"{self.node_id} = {value:g} outside [{self.minimum:g}, {self.maximum:g}]")
        return value

    def raw_for(self, value: TagValue) -> TagValue:
        """Inverse of :meth:`convert` (what a simulated PLC writes for ``value``)."""
        return value if isinstance(value, str) else (value - self.offset) / self.scale


SecurityPolicy = Literal["None", "Basic256Sha256"]
SecurityMode = Literal["SignAndEncrypt", "Sign"]
Timestamps = Literal["source", "receive"]
SECURITY_MODES = get_args(SecurityMode)
DEFAULT_QUEUE_SIZE = 100  # values per tag between two publishes (PlcConfig.queue_size)


@dataclass(frozen=True)
class PlcConfig:
    endpoint: str
    security_policy: SecurityPolicy
    username: str
    password: str
    certificate: Path | None  # the bridge's own certificate and key (Basic256Sha256)
    private_key: Path | None
    angle_source: str
    tags: tuple[TagSpec, ...]
    # back-off between attempts while the PLC is away: it cannot know when the PLC returns, so
    # it never waits long; a refused certificate or password waits reconnect_refused_s
    reconnect_min_s: float = 0.5
    reconnect_max_s: float = 1.0
    reconnect_refused_s: float = 10.0
    # "source": stamp messages with the PLC's SourceTimestamp (when it sampled; needs the PLC's
    # clock synchronised with the twin's), "receive": with the bridge's clock on arrival
    timestamps: Timestamps = "source"
    # a password over the None policy travels in plain text: only when the config says so
    allow_plaintext_password: bool = False
    security_mode: SecurityMode = "SignAndEncrypt"
    # folder of the PLC server certificates the bridge trusts (Basic256Sha256): credentials go
    # to no server outside it
    trusted_servers: Path | None = None
    # the bridge's OPC UA subscription: the PLC sends what changed every publishing interval
    # (the longest a change waits), sampling each tag every sampling interval (0: as fast as the
    # PLC does, or on change); a PLC revises both to what it supports
    publishing_interval_ms: float = 10.0
    sampling_interval_ms: float = 0.0
    # values a PLC keeps per tag between two publishes: a PLC that samples faster than it
    # publishes (or a publish that is late) sends every sample, not only the newest: 100 holds
    # 10 s of a 10 Hz tag (measured: with 10, a bridge stalled > 0.25 s on a loaded machine lost
    # load cells of a plc-sim at --rate 4, and weighed 0.25 % off)
    queue_size: int = DEFAULT_QUEUE_SIZE
    # tags of one message whose SourceTimestamps lie this close are one PLC sample: a PLC that
    # stamps each tag as it samples it spreads one cycle over a few ms (0: equal stamps only).
    # Keep it below half the PLC's sample period.
    sample_window_ms: float = 5.0


def plc_config_from_dict(tree: dict[str, Any], base: Path = Path()) -> PlcConfig:
    """Check and build the PLC config; file paths are relative to ``base`` (the file's folder)."""
    try:
        tags = tuple(
            TagSpec(node_id=str(t["node_id"]), message=str(t["message"]), field=str(t["field"]),
                    scale=float(t.get("scale", 1.0)), offset=float(t.get("offset", 0.0)),
                    minimum=float(t.get("min", -math.inf)), maximum=float(t.get("max", math.inf)))
            for t in tree["tags"]
        )
        security = tree.get("security", {}) or {}
        config = PlcConfig(
            endpoint=str(tree["endpoint"]),
            security_policy=cast(SecurityPolicy, str(security.get("policy", "None"))),
            username=str(security.get("username", "")),
            password=str(security.get("password", "")),
            certificate=config_file_path(base, security.get("certificate")),
            private_key=config_file_path(base, security.get("private_key")),
            angle_source=str(tree.get("angle_source", "plc")),
            tags=tags,
            reconnect_min_s=float(tree.get("reconnect_min_s", PlcConfig.reconnect_min_s)),
            reconnect_max_s=float(tree.get("reconnect_max_s", PlcConfig.reconnect_max_s)),
            reconnect_refused_s=float(tree.get("reconnect_refused_s", PlcConfig.reconnect_refused_s)),
            timestamps=cast(Timestamps, str(tree.get("timestamps", "source"))),
            allow_plaintext_password=security.get("allow_plaintext_password", False) is True,
            security_mode=cast(SecurityMode, str(security.get("mode", "SignAndEncrypt"))),
            trusted_servers=config_file_path(base, security.get("trusted_servers")),
            publishing_interval_ms=float(tree.get("publishing_interval_ms", 10.0)),
            sampling_interval_ms=float(tree.get("sampling_interval_ms", 0.0)),
            queue_size=tree.get("queue_size", DEFAULT_QUEUE_SIZE),
            sample_window_ms=float(tree.get("sample_window_ms", 5.0)),
        )
    except (KeyError, TypeError, AttributeError) as exc:
        raise InputError(f"PLC config: missing or malformed key {exc}") from exc
    _check_session(config)
    _check_tags(tags)
    return config


def _check_session(config: PlcConfig) -> None:
    """The endpoint's security, intervals and queue: each refused in one line."""
    if config.security_policy not in get_args(SecurityPolicy):
        raise InputError("PLC config: security.policy must be None or Basic256Sha256, "
                         f"got {config.security_policy!r}")
    if config.security_mode not in SECURITY_MODES:
        raise InputError(f"PLC config: security.mode must be one of {list(SECURITY_MODES)}, "
                         f"got {config.security_mode!r}")
    if config.security_policy == "None" and config.password and not config.allow_plaintext_password:
        raise InputError("PLC config: a password with security.policy None would travel in plain text: use "
                         "Basic256Sha256 (certificate, private_key, trusted_servers), or set "
                         "security.allow_plaintext_password: true if the network is trusted")
    if config.security_policy == "Basic256Sha256":
        files = {"certificate": config.certificate, "private_key": config.private_key}
        empty = "the bridge would trust no PLC; copy the PLC's certificate there"
        check_security_paths("PLC config", files, ("trusted_servers", config.trusted_servers, empty),
                             "`ladle-twin plc-certs DIR` makes a self-signed set for trials")
    for name, most in (("publishing_interval_ms", 60_000), ("sampling_interval_ms", 60_000),
                       ("sample_window_ms", 1000)):
        value = getattr(config, name)
        if not (math.isfinite(value) and 0.0 <= value <= most):
            raise InputError(f"PLC config: {name} must be in [0, {most}] ms, got {value!r}")
    for name in ("reconnect_min_s", "reconnect_max_s", "reconnect_refused_s"):
        value = getattr(config, name)
        if not (math.isfinite(value) and 0.05 <= value <= 3600.0):
            raise InputError(f"PLC config: {name} must be in [0.05, 3600] s, got {value!r}")
    if config.reconnect_max_s < config.reconnect_min_s:
        raise InputError(f"PLC config: reconnect_max_s ({config.reconnect_max_s:g}) is below reconnect_min_s "
                         f"({config.reconnect_min_s:g})")
    if not (isinstance(config.queue_size, int) and not isinstance(config.queue_size, bool)
            and 1 <= config.queue_size <= 10_000):
        raise InputError(f"PLC config: queue_size must be an integer in [1, 10000], "
                         f"got {config.queue_size!r}")
    if config.timestamps not in get_args(Timestamps):
        raise InputError(f"PLC config: timestamps must be source or receive, got {config.timestamps!r}")


def _check_tags(tags: tuple[TagSpec, ...]) -> None:
    """Each tag a field of a message, once; each message with every field."""
    seen: dict[tuple[str, str], str] = {}
    for tag in tags:
        if tag.message not in MESSAGE_FIELDS:
            raise InputError(
                f"PLC config: tag {tag.node_id}: message must be one of {sorted(MESSAGE_FIELDS)}")
        if tag.field not in MESSAGE_FIELDS[tag.message]:
            raise InputError(f"PLC config: tag {tag.node_id}: {tag.message} has no field {tag.field!r}")
        if tag.scale == 0.0 or not math.isfinite(tag.scale):
            raise InputError(f"PLC config: tag {tag.node_id}: scale must be finite and non-zero")
        if (tag.message, tag.field) in seen:
            raise InputError(f"PLC config: {tag.message}.{tag.field} mapped twice")
        seen[(tag.message, tag.field)] = tag.node_id
    for message in {t.message for t in tags}:
        missing = set(MESSAGE_FIELDS[message]) - {f for (m, f) in seen if m == message} \
            - set(OPTIONAL_FIELDS.get(message, ()))
        if missing:
            raise InputError(f"PLC config: {message} lacks tags for {sorted(missing)}")


def load_plc_config(path: Path) -> PlcConfig:
    return plc_config_from_dict(yaml_mapping(path, "PLC config"), Path(path).resolve().parent)


@dataclass(frozen=True)
class PlcSample:
    """One complete input message: its fields and the PLC's SourceTimestamp (s), if any."""

    message: str
    fields: dict[str, TagValue]
    source_time: float | None


@dataclass
class _OpenSample:
    fields: dict[str, TagValue]  # those that came
    since: float  # the clock when the first came
    batches: int = 0  # publish responses it stayed open over
    superseded: bool = False  # a tag of its message stamped later came


class MessageAssembler:
    """Collects tag values into complete input messages, one per PLC sample.

    The tags of one message change one by one (one OPC UA data change each), and a publish
    response lists a monitored item's queued values together (main t1, main t2, aux t1, aux t2
    when two samples fell in one publishing interval): values are grouped by their
    SourceTimestamp, and a sample goes out once every field of it came, or at the end of the
    publish response (:meth:`end_batch`) that brought a tag of the same message stamped later
    (the PLC's next sample of it began: the tags of one sample may come in two responses, or
    more on a PLC that writes them apart; a tag that did not change sends nothing, and keeps its
    value), or when the caller :meth:`flush` es it after a while (nothing newer came: the PLC
    quiet). Without SourceTimestamps, a whole response after the one it began in is the sign.
    Samples go out in stamp order: one that is complete sends the older ones first. Without
    SourceTimestamps a tag changing again starts the next sample. A PLC that stamps each tag as
    it samples it gives one cycle's tags stamps a little apart: a tag joins the open sample
    stamped within ``window`` s of it that lacks its field, and the sample takes the earliest
    stamp of its tags.
    Publishing on every single change would send, e.g., a load cell message with the new
    main hoist and the old aux hoist value at the new stamp.
    """

    def __init__(self, tags: tuple[TagSpec, ...], clock: Callable[[], float] = time.monotonic,
                 window: float = 0.0) -> None:
        self.by_node = {t.node_id: t for t in tags}
        self.mapped = {m: tuple(t.field for t in tags if t.message == m) for m in {t.message for t in tags}}
        self.clock = clock
        self.window = non_negative("window", window)
        self._values: dict[str, dict[str, TagValue]] = {}  # message -> the fields as last sent
        self._pending: dict[str, dict[float | None, _OpenSample]] = {}  # message -> its open samples by stamp

    def reset(self) -> None:
        """Forget every value (after a reconnection nothing old may be re-sent)."""
        self._values.clear()
        self._pending.clear()

    def update(self, node_id: str, raw: Any, source_time: float | None = None) -> list[PlcSample]:
        """Apply one tag update; the samples it closes (its own, if complete, and older ones).

        Raises :class:`BadTagValueError` for a bad value or an unknown tag; the last good value of
        that field is kept.
        """
        tag = self.by_node.get(node_id)
        if tag is None:
            raise BadTagValueError("unknown_tag", node_id)
        value = tag.convert(raw)
        pending = self._pending.setdefault(tag.message, {})
        closed = []
        if source_time is None and None in pending and tag.field in pending[None].fields:
            closed = self._close(tag.message, None)
        if source_time is not None and self.window > 0.0:
            source_time = self._sample_of(pending, tag.field, source_time)
        fields = pending.setdefault(source_time, _OpenSample({}, self.clock())).fields
        fields[tag.field] = value
        if source_time is not None:
            for stamp, sample in pending.items():
                if stamp is not None and source_time > stamp + self.window:
                    sample.superseded = True
        if len(fields) == len(self.mapped[tag.message]):  # every field of it came: complete
            closed += self._close(tag.message, source_time)
        return closed

    def _sample_of(self, pending: dict[float | None, _OpenSample], field: str,
                   stamp: float) -> float:
        """The stamp of the open sample a tag stamped ``stamp`` belongs to (re-stamped to the
        earlier of the two), or ``stamp`` for a sample of its own."""
        near = [t for t, sample in pending.items()
                if t is not None and abs(t - stamp) <= self.window and field not in sample.fields]
        if not near:
            return stamp
        joined = min(near, key=lambda t: abs(t - stamp))
        if stamp < joined and stamp not in pending:
            pending[stamp] = pending.pop(joined)
            return stamp
        return joined

    def end_batch(self) -> list[PlcSample]:
        """The data changes of one publish response are all in: close the samples a later one of
        their message followed (their missing tags did not change), and those without a stamp that
        stayed open over a whole response after the one they began in."""
        for pending in self._pending.values():
            for sample in pending.values():
                sample.batches += 1
        return self._close_where(lambda stamp, sample: sample.superseded if stamp is not None
                                 else sample.batches >= 2)

    def flush(self, held: float = 0.0) -> list[PlcSample]:
        """Close the samples held for at least ``held`` s of the clock (0: all): a sample whose
        tags did not all change, when no publish response came after it."""
        now = self.clock()
        return self._close_where(lambda _, sample: now - sample.since >= held)

    def _close_where(self, due: Callable[[float | None, _OpenSample], bool]) -> list[PlcSample]:
        closed = []
        for message, pending in list(self._pending.items()):
            for stamp in [t for t, sample in pending.items() if due(t, sample)]:
                if stamp in pending:  # not closed with a newer one yet
                    closed += self._close(message, stamp)
        return closed

    def _close(self, message: str, source_time: float | None) -> list[PlcSample]:
        """Send the sample stamped ``source_time`` and the older ones still open, oldest first,
        each with the fields it lacks as the sample before it had them."""
        pending = self._pending[message]
        older = sorted(t for t in pending if t is not None and source_time is not None and t < source_time)
        out = []
        for stamp in (*older, source_time):
            fields = self._values.setdefault(message, {})
            fields.update(pending.pop(stamp).fields)
            if len(fields) == len(self.mapped[message]):  # not every field known yet: just connected
                unmapped = {f: "" for f in MESSAGE_FIELDS[message] if f not in fields}  # an optional one
                out.append(PlcSample(message, {**fields, **unmapped}, stamp))
        return out
