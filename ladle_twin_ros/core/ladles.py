"""Which ladle a charge poured: the plant's ladle tracking (``crane/ladle_id``) matched to charges.

A plant's ladle tracking says which ladle (and which heat of hot metal) a crane hooked: once when
it is hooked, or again and again (a bag may repeat it every 30 s, or carry it once). A charge
takes the identity of its own ladle by stamps alone, whatever order the messages came in:

1. the last identity stamped from the moment the previous ladle left the hooks up to the
   charge's weighing (a correction before the weighing wins over the first word);
2. else the first one stamped during the charge (a twin that joined late, a tracking that
   speaks a few seconds after the hook);
3. else none: ``""`` (everything still works, the charge is only not known by its ladle).

An identity stamped before the previous ladle left the hooks is that ladle's, never the next
one's: a tracking that named only the first ladle of a shift does not name the others.

The c a charge pours with (:func:`charge_c`) is chosen when it is weighed, before it pours: its
ladle's own (core.drift.ladle_c) if the identity known by then (rule 1) names a ladle with
charges that ended before its hook, else the plant's. An identity heard only later names the
charge's summary but does not change the c of its pour, offline as live.
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass

from ladle_twin_ros.core.charges import Charge
from ladle_twin_ros.core.drift import ladle_c
from ladle_twin_ros.core.validation import InputError

IDENTITIES_KEPT = 4096  # identities remembered (a day of one every 30 s is 2880)
ID_LENGTH = 200  # characters at most in a ladle or heat id (the history's columns)


@dataclass(frozen=True)
class LadleIdentity:
    """A ladle and the heat it carries, as the plant's tracking names them (``""``: not known)."""

    ladle_id: str = ""
    heat_id: str = ""

    def __post_init__(self) -> None:
        for name in ("ladle_id", "heat_id"):
            value = getattr(self, name)
            if len(value) > ID_LENGTH or not value.isprintable():
                raise InputError(f"{name} must be at most {ID_LENGTH} printable characters, got {value!r}")
            object.__setattr__(self, name, value.strip())

    @property
    def known(self) -> bool:
        return bool(self.ladle_id)


UNKNOWN_LADLE = LadleIdentity()


class IdentityLog:
    """The identities heard, by stamp (any arrival order); :meth:`of_charge` picks a charge's."""

    def __init__(self, kept: int | None = IDENTITIES_KEPT) -> None:
        self.kept = kept  # the newest kept (a live node); None: all (a bag's)
        self._stamps: list[float] = []  # sorted; an identity of the same stamp after those before
        self._identities: list[LadleIdentity] = []

    def __len__(self) -> int:
        return len(self._stamps)

    def __iter__(self) -> Iterator[tuple[float, LadleIdentity]]:
        """(stamp, identity) by stamp."""
        return zip(self._stamps, self._identities, strict=True)

    def add(self, time: float, identity: LadleIdentity) -> None:
        """An identity stamped ``time`` (s); one without a ladle id says nothing and is ignored."""
        if math.isfinite(time) and identity.known:
            k = bisect_right(self._stamps, time)
            self._stamps.insert(k, time)
            self._identities.insert(k, identity)
            if self.kept is not None:
                del self._stamps[:-self.kept], self._identities[:-self.kept]

    def of_charge(self, charge: Charge) -> LadleIdentity:
        """The identity ``charge`` takes (the module's rule)."""
        end = charge.ended_at if charge.ended_at is not None else math.inf
        return self.pick(charge.previous_left_at, _weighed(charge), end)

    def at_weighing(self, charge: Charge) -> LadleIdentity:
        """The identity ``charge`` has by its weighing (rule 1 alone: what a twin knows then)."""
        return self.pick(charge.previous_left_at, _weighed(charge), _weighed(charge))

    def pick(self, after: float, weighed: float, end: float) -> LadleIdentity:
        """The last identity stamped in [``after``, ``weighed``], else the first in (``weighed``,
        ``end``), else none."""
        first = bisect_left(self._stamps, after)
        upto = bisect_right(self._stamps, weighed)
        if upto > first:
            return self._identities[upto - 1]
        if upto < len(self._stamps) and self._stamps[upto] < end:
            return self._identities[upto]
        return UNKNOWN_LADLE


def _weighed(charge: Charge) -> float:
    """The stamp by which ``charge`` was weighed: the load cell sample that completed it."""
    for stamp in (charge.weighed_until, charge.weighed_at):
        if stamp is not None:
            return stamp
    return charge.hooked_at


LadleCharges = Mapping[str, Sequence[tuple[float, float]]]  # ladle -> (end stamp s, optimum c) of its charges


def charge_c(charge: Charge, identities: IdentityLog, known: LadleCharges,
             plant_c: float) -> tuple[float, str]:
    """The c ``charge`` pours with and where it comes from (``"ladle"`` or ``"plant"``)."""
    ladle = identities.at_weighing(charge)
    own = ladle_c(known.get(ladle.ladle_id, ()), charge.hooked_at) if ladle.known else None
    return (own, "ladle") if own is not None else (plant_c, "plant")
