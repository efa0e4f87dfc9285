"""An asyncio event loop on a thread of its own, for a node whose rclpy executor owns the main
thread and which serves or reads OPC UA (asyncua) at the same time (no rclpy here)."""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import threading
from collections.abc import Callable, Coroutine
from typing import Any, TypeVar

T = TypeVar("T")


class LoopThread:
    """``start(setup)`` runs ``setup()`` on the loop and raises its error in the caller; then
    :meth:`submit` hands coroutines over without blocking; ``stop(teardown)`` runs
    ``teardown()`` on the loop, then ends it."""

    def __init__(self, name: str) -> None:
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def _run(self) -> None:
        asyncio.set_event_loop(self.loop)
        self.loop.run_forever()
        self.loop.close()

    def start(self, setup: Callable[[], Coroutine[Any, Any, Any]] | None = None,
              timeout: float = 30.0) -> None:
        self._thread.start()
        if setup is not None:
            self.submit(setup()).result(timeout)

    def submit(self, coroutine: Coroutine[Any, Any, T]) -> concurrent.futures.Future[T]:
        return asyncio.run_coroutine_threadsafe(coroutine, self.loop)

    def stop(self, teardown: Callable[[], Coroutine[Any, Any, Any]] | None = None,
             timeout: float = 5.0) -> None:
        if not self._thread.is_alive():
            return
        if teardown is not None:
            # a server or client going down badly must not keep the node up
            with contextlib.suppress(Exception):
                self.submit(teardown()).result(timeout)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(timeout)
