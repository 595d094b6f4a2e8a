"""Fan-out of board changes to open pages: thread-safe publish, one asyncio waiter per viewer.

Each message is the whole picture, so a viewer only ever needs the latest one: a slow viewer skips
intermediate pictures instead of queueing them (no unbounded memory, no blocking of the writer).
:meth:`Hub.publish` may be called from any thread (HTTP worker threads, an in-process replay).
"""

from __future__ import annotations

import asyncio
import contextlib
import threading


class Subscriber:
    """One open page: the latest message for it and an event set when a newer one arrives."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.loop = loop
        self.wake = asyncio.Event()
        self.latest: tuple[int, str] | None = None

    async def next_message(self, after_seq: int) -> tuple[int, str]:
        """Wait for a message newer than ``after_seq``; returns (seq, text)."""
        while True:
            latest = self.latest
            if latest is not None and latest[0] > after_seq:
                return latest
            self.wake.clear()
            latest = self.latest
            if latest is not None and latest[0] > after_seq:
                return latest
            await self.wake.wait()


class Hub:
    """The set of open pages; :meth:`publish` hands each the newest picture."""

    def __init__(self) -> None:
        self._subscribers: set[Subscriber] = set()
        self._lock = threading.Lock()

    def subscribe(self) -> Subscriber:
        """Register a viewer on the running event loop (call from a coroutine)."""
        subscriber = Subscriber(asyncio.get_running_loop())
        with self._lock:
            self._subscribers.add(subscriber)
        return subscriber

    def unsubscribe(self, subscriber: Subscriber) -> None:
        with self._lock:
            self._subscribers.discard(subscriber)

    def __len__(self) -> int:
        with self._lock:
            return len(self._subscribers)

    def publish(self, seq: int, text: str) -> None:
        """Give every viewer the picture ``text`` of log position ``seq``; from any thread."""
        with self._lock:
            subscribers = list(self._subscribers)
        for subscriber in subscribers:
            if subscriber.latest is None or subscriber.latest[0] < seq:
                subscriber.latest = (seq, text)
            try:
                subscriber.loop.call_soon_threadsafe(subscriber.wake.set)
            except RuntimeError:  # its event loop has closed: the page is gone
                with contextlib.suppress(KeyError), self._lock:
                    self._subscribers.remove(subscriber)
