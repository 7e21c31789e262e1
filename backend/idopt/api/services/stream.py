"""Fan-out of stream messages to websocket clients, each with a bounded queue.

Publishing is thread-safe (run workers are threads) and never blocks: a client whose queue is
full is dropped, so a slow client cannot slow a run down.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections import defaultdict

#: put in a subscriber's queue when it overflowed; the websocket closes on it
DROPPED = {"type": "dropped"}


class Subscriber:
    def __init__(self, topic: str, maxsize: int):
        self.topic = topic
        self.queue: asyncio.Queue = asyncio.Queue(maxsize=maxsize)
        self.dropped = False


class Broadcaster:
    def __init__(self, loop: asyncio.AbstractEventLoop, queue_size: int):
        self.loop = loop
        self.queue_size = queue_size
        self.topics: dict[str, set[Subscriber]] = defaultdict(set)

    def subscribe(self, topic: str) -> Subscriber:
        sub = Subscriber(topic, self.queue_size)
        self.topics[topic].add(sub)
        return sub

    def unsubscribe(self, sub: Subscriber) -> None:
        self.topics[sub.topic].discard(sub)

    def publish(self, topic: str, message: dict) -> None:
        """Deliver to every subscriber of ``topic``; callable from any thread."""
        if self.loop.is_closed():
            return
        with contextlib.suppress(RuntimeError):  # the loop stopped between the check and the call
            self.loop.call_soon_threadsafe(self._deliver, topic, message)

    def _deliver(self, topic: str, message: dict) -> None:
        for sub in list(self.topics.get(topic, ())):
            if sub.dropped:
                continue
            try:
                sub.queue.put_nowait(message)
            except asyncio.QueueFull:
                sub.dropped = True
                while not sub.queue.empty():
                    sub.queue.get_nowait()
                sub.queue.put_nowait(DROPPED)
