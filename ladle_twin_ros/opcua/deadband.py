"""Deadbands of OPC UA monitored items as the specification defines them, for the twin's servers.

SCADA and HMI clients subscribe to analog values with a deadband, so a noisy value does not
flood them. OPC UA Part 4, 7.22.2: a change is reported when it differs from the *last value
reported* (the last one queued for the client) by more than the AbsoluteDeadband; Part 8, 7.2:
a PercentDeadband is that share of the variable's EURange (high - low), for AnalogItems that
have one. asyncua 2.1 compares each value with the previous value *written*, so a value moving
in steps smaller than the deadband is never reported again (a tilt ramping 0.5 deg per sample
under a 0.6 deg deadband stayed at its first value), and it reports every change under a
PercentDeadband. :func:`use_conformant_deadbands` puts :class:`DeadbandMonitoredItems` in
asyncua's place for every server of the process (the HMI server and plc-sim).
"""

from __future__ import annotations

import math
from typing import Any

from asyncua import ua
from asyncua.server import internal_subscription
from asyncua.server.monitored_item_service import MonitoredItemData, MonitoredItemService, MonitoredItemValues
from asyncua.ua.attribute_ids import AttributeIds
from asyncua.ua.object_ids import ObjectIds
from asyncua.ua.status_codes import StatusCodes

_HAS_PROPERTY = ua.NodeId(ua.Int32(ObjectIds.HasProperty))

__all__ = ["DeadbandMonitoredItems", "deadband_exceeded", "use_conformant_deadbands"]


def deadband_exceeded(deadband_type: int, deadband_value: float, reported: float, current: float,
                      span: float | None) -> bool:
    """Whether ``current`` is to be reported after ``reported`` (Part 4 7.22.2, Part 8 7.2);
    ``span``: the variable's EURange high - low (PercentDeadband only)."""
    delta = abs(current - reported)
    if math.isnan(delta):  # NaN (not heard from yet) to a number or back is a change
        return not (math.isnan(current) and math.isnan(reported))
    if deadband_type == ua.DeadbandType.Absolute:
        return delta > deadband_value
    if deadband_type == ua.DeadbandType.Percent and span is not None:
        return delta > deadband_value / 100.0 * span
    return True


def _deadband(flt: Any) -> tuple[int, float] | None:
    """(type, value) of a DataChangeFilter with a deadband, else None. By its fields: asyncua
    decodes a client's filter into a class of its own, not ``ua.DataChangeFilter``."""
    kind = getattr(flt, "DeadbandType", None)
    if kind is None or kind == ua.DeadbandType.None_:
        return None
    return int(kind), float(flt.DeadbandValue)


class DeadbandMonitoredItems(MonitoredItemService):
    """asyncua's monitored items, compared with the last value reported and with PercentDeadband
    on the EURange; a deadband the item cannot have is refused at creation."""

    async def _create_data_change_monitored_item(
        self, params: ua.MonitoredItemCreateRequest
    ) -> ua.MonitoredItemCreateResult:
        deadband = _deadband(params.RequestedParameters.Filter)
        if deadband is not None:
            kind, value = deadband
            refused = None
            percent = kind == ua.DeadbandType.Percent
            if not (math.isfinite(value) and 0.0 <= value <= (100.0 if percent else math.inf)):
                refused = StatusCodes.BadDeadbandFilterInvalid
            elif kind != ua.DeadbandType.Absolute and not percent:
                refused = StatusCodes.BadMonitoredItemFilterUnsupported
            elif percent and self._eu_span(params.ItemToMonitor.NodeId) is None:
                refused = StatusCodes.BadMonitoredItemFilterUnsupported  # no EURange to take a share of
            if refused is not None:
                return ua.MonitoredItemCreateResult(StatusCode=ua.StatusCode(ua.UInt32(refused)))
        return await super()._create_data_change_monitored_item(params)

    def _make_monitored_item_common(
        self, params: ua.MonitoredItemCreateRequest
    ) -> tuple[ua.MonitoredItemCreateResult, MonitoredItemData]:
        result, mdata = super()._make_monitored_item_common(params)
        mdata.mvalue = _Reported(self._eu_span(params.ItemToMonitor.NodeId))
        return result, mdata

    def _is_deadband_exceeded(self, values: MonitoredItemValues, flt: ua.DataChangeFilter) -> bool:
        assert isinstance(values, _Reported)
        current = values.get_current_datavalue()
        exceeded = True
        deadband = _deadband(flt)
        last = values.reported
        if (deadband is not None and current is not None and last is not None
                and current.StatusCode == last.StatusCode):  # a status change is always reported
            now, before = _number(current), _number(last)
            if now is not None and before is not None:
                exceeded = deadband_exceeded(*deadband, before, now, values.span)
        if exceeded:
            values.reported = current
        return exceeded

    def _eu_span(self, node_id: ua.NodeId) -> float | None:
        """EURange high - low of the variable ``node_id``, or None if it has none."""
        node = self.aspace.get(node_id)
        if node is None:
            return None
        for ref in node.references:
            if ref.IsForward and ref.ReferenceTypeId == _HAS_PROPERTY and ref.BrowseName.Name == "EURange":
                span = self.aspace.read_attribute_value(ref.NodeId, AttributeIds.Value).Value
                if span is not None and isinstance(span.Value, ua.Range):
                    return float(span.Value.High - span.Value.Low)
        return None


class _Reported(MonitoredItemValues):
    """The values of one monitored item, with the last one reported and its EURange span."""

    def __init__(self, span: float | None) -> None:
        super().__init__()
        self.span = span
        self.reported: ua.DataValue | None = None


def _number(value: ua.DataValue) -> float | None:
    v = value.Value.Value if value.Value is not None else None
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None


def use_conformant_deadbands() -> None:
    """Every asyncua server of this process creates its subscriptions' monitored items as
    :class:`DeadbandMonitoredItems`."""
    internal_subscription.MonitoredItemService = DeadbandMonitoredItems  # type: ignore[attr-defined]
