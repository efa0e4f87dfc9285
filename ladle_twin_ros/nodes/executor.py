"""The executor of the twin's processes (each node, the replay's player).

rclpy's SingleThreadedExecutor builds its wait set afresh in Python for every wait, makes an rcl
timer for every timeout, runs each callback as a Task whose handler triggers the executor's guard
condition (so the next wait returns at once, with nothing), and takes one message per wait: about
0.5 ms of CPU per message received here, most of a node's CPU in a replay (docs/performance.md).
This one keeps its wait set while the nodes' entities stay the same, waits with rcl's own timeout,
calls the callbacks directly, and hands every message a ready subscription holds (up to
``MAX_TAKE``), in order, to its callback before the next wait. Each topic's messages still come
in their order; which topic's come first was never fixed (DDS orders per topic only).

It runs what the twin's processes create: subscriptions, timers, guard conditions, services (a
node's parameter services) and QoS event handlers. A node with a client is refused; a callback
that awaits is refused when it does. One thread creates, spins and destroys (no callback groups:
one thread runs every callback, in turn).
"""

from __future__ import annotations

import inspect
import itertools
from collections.abc import Callable
from typing import Any

from rclpy.context import Context
from rclpy.exceptions import InvalidHandle
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription
from rclpy.utilities import timeout_sec_to_nsec
from rclpy.waitable import NumberOfEntities

MAX_TAKE = 100  # messages taken from one subscription per wait at most (then the others' turn)


def _call(callback: Callable[..., Any], *args: Any) -> Any:
    result = callback(*args)
    if inspect.iscoroutine(result):  # a coroutine callback that never awaits runs to its end
        try:
            result.send(None)
        except StopIteration as done:
            return done.value
        result.close()
        raise RuntimeError(f"{callback!r} awaited: DrainingExecutor runs no coroutine that waits")
    return result


class DrainingExecutor(Executor):
    """See the module docstring. ``spin_once(timeout_sec)`` waits once (at most ``timeout_sec``;
    ``None`` for ever) and runs what is ready: timers, then subscriptions, guard conditions,
    services, QoS events."""

    def __init__(self, *, context: Context | None = None) -> None:
        super().__init__(context=context)
        self._layout: tuple[int, ...] = ()
        self._wait_set: Any = None
        self._subscriptions: list[Any] = []
        self._timers: list[Any] = []
        self._guards: list[Any] = []
        self._services: list[Any] = []
        self._waitables: list[Any] = []

    def _refresh(self) -> None:
        nodes = self.get_nodes()
        subscriptions = [s for n in nodes for s in n.subscriptions]
        timers = [t for n in nodes for t in n.timers]
        guards = [g for n in nodes for g in n.guards]
        services = [s for n in nodes for s in n.services]
        waitables = [w for n in nodes for w in n.waitables]
        layout = tuple(map(id, itertools.chain(subscriptions, timers, guards, services, waitables)))
        if layout == self._layout and self._wait_set is not None:
            return
        if any(True for n in nodes for _ in n.clients):
            raise NotImplementedError("DrainingExecutor serves no clients")
        count = NumberOfEntities(len(subscriptions), len(guards) + 2, len(timers), 0, len(services))
        for waitable in waitables:
            count += waitable.get_num_entities()
        self._wait_set = _rclpy.WaitSet(count.num_subscriptions, count.num_guard_conditions,
                                        count.num_timers, count.num_clients, count.num_services,
                                        count.num_events, self._context.handle)
        self._layout = layout
        self._subscriptions, self._timers, self._guards = subscriptions, timers, guards
        self._services, self._waitables = services, waitables

    def spin_once(self, timeout_sec: float | None = None) -> None:
        if self._is_shutdown:
            return
        self._refresh()
        if not self._wait(timeout_sec_to_nsec(timeout_sec)):
            return
        wait_set = self._wait_set
        ready_timers = wait_set.get_ready_entities("timer")
        ready_subs = wait_set.get_ready_entities("subscription")
        ready_guards = wait_set.get_ready_entities("guard_condition")
        ready_services = wait_set.get_ready_entities("service")
        # QoS events are taken before a callback could make another wait set
        events = [(w, w.take_data()) for w in self._waitables if w.is_ready(wait_set)]
        for timer in (t for t in self._timers if t.handle.pointer in ready_timers):
            self._run_timer(timer)
        for sub in (s for s in self._subscriptions if s.handle.pointer in ready_subs):
            self._drain(sub)
        for guard in (g for g in self._guards if g.handle.pointer in ready_guards and g.callback is not None):
            _call(guard.callback)
        for srv in (s for s in self._services if s.handle.pointer in ready_services):
            self._serve(srv)
        for waitable, data in events:
            _call(waitable.execute, data)

    def _wait(self, timeout_nsec: int) -> bool:
        """Wait on every entity; False if the executor was shut down meanwhile."""
        wait_set = self._wait_set
        wait_set.clear_entities()
        for sub in self._subscriptions:
            wait_set.add_subscription(sub.handle)
        for timer in self._timers:
            wait_set.add_timer(timer.handle)
        for guard in (*self._guards, self._guard, self._sigint_gc):
            wait_set.add_guard_condition(guard.handle)
        for srv in self._services:
            wait_set.add_service(srv.handle)
        for waitable in self._waitables:
            waitable.add_to_wait_set(wait_set)
        context = self._context.handle
        if context is None:  # the context was shut down
            raise ExternalShutdownException()
        with context:
            wait_set.wait(timeout_nsec)
        if self._is_shutdown:
            return False
        if not self._context.ok():
            raise ExternalShutdownException()
        return True

    @staticmethod
    def _run_timer(timer: Any) -> None:
        try:
            with timer.handle:
                if not timer.handle.is_timer_ready():  # cancelled meanwhile (rcl's ready flag lags)
                    return
                timer.handle.call_timer()
        except InvalidHandle:  # destroyed by an earlier callback of this wait
            return
        _call(timer.callback)

    @staticmethod
    def _drain(sub: Subscription) -> None:
        taken: list[tuple[Any, ...]] = []
        message_only = sub._callback_type is Subscription.CallbackType.MessageOnly
        try:
            with sub.handle:
                while len(taken) < MAX_TAKE:
                    info = sub.handle.take_message(sub.msg_type, sub.raw)
                    if info is None:
                        break
                    taken.append((info[0],) if message_only else tuple(info))
        except InvalidHandle:
            return
        for args in taken:
            _call(sub.callback, *args)

    @staticmethod
    def _serve(srv: Any) -> None:
        try:
            with srv.handle:
                request, header = srv.handle.service_take_request(srv.srv_type.Request)
        except InvalidHandle:
            return
        if header is not None:
            srv.send_response(_call(srv.callback, request, srv.srv_type.Response()), header)
