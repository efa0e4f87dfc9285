"""InputWait: late when the input has not come for the limit and the hold lasted a check period."""

from __future__ import annotations

from ladle_twin_ros.core.input_wait import InputWait


def test_late_after_the_limit_without_the_input_once_held_a_check_period() -> None:
    wait = InputWait(1.0)
    assert wait.check_period == 0.25
    assert wait.late(0.0)  # never heard: nothing waits for it
    wait.heard(0.0)
    assert not wait.late(0.9)  # held from 0.9 s
    assert not wait.late(1.1)  # the limit is over, the hold not a check period old
    assert wait.late(1.2)
    assert wait.late(3.0)  # late until it comes
    wait.heard(3.0)
    assert not wait.late(5.0)  # a node busy from 3 to 5 s reads the input in its queue first
    assert wait.late(5.25)


def test_an_outage_makes_each_later_hold_late_after_a_check_period() -> None:
    wait = InputWait(1.0)
    wait.heard(0.0)
    assert wait.late(0.5) is False and wait.late(1.2) is True
    wait.holding_since = None  # a new hold (what was held went on without the input)
    assert not wait.late(2.0) and wait.late(2.25)
