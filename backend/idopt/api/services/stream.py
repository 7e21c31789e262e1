"""Fan-out of stream messages to websocket clients, each with a bounded queue.

Publishing is thread-safe (run workers report from threads) and never blocks: a client whose
queue is full is dropped, so a slow client cannot slow a run down. Each message is encoded to
JSON once, however many clients receive it.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections import defaultdict
from typing import Any, NamedTuple


class Outgoing(NamedTuple):
    """A message as queued for a client: its seq (None for unnumbered ones) and its JSON text."""

    seq: int | None
    text: str


#: put in a subscriber's queue when it overflowed; the websocket closes on it
DROPPED = Outgoing(None, '{"type": "dropped"}')


class Subscriber:
    def __init__(self, topic: str, maxsize: int):
        self.topic = topic
        self.queue: asyncio.Queue[Outgoing] = asyncio.Queue(maxsize=maxsize)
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
        if not self.topics[sub.topic]:
            del self.topics[sub.topic]

    def publish(self, topic: str, message: dict[str, Any]) -> None:
        """Deliver to every subscriber of ``topic``; callable from any thread."""
        if self.loop.is_closed():
            return
        with contextlib.suppress(RuntimeError):  # the loop stopped between the check and the call
            self.loop.call_soon_threadsafe(self._deliver, topic, message)

    def _deliver(self, topic: str, message: dict[str, Any]) -> None:
        subscribers = self.topics.get(topic)
        if not subscribers:
            return
        item = Outgoing(message.get("seq"), json.dumps(message))
        for sub in list(subscribers):
            if sub.dropped:
                continue
            try:
                sub.queue.put_nowait(item)
            except asyncio.QueueFull:
                sub.dropped = True
                while not sub.queue.empty():
                    sub.queue.get_nowait()
                sub.queue.put_nowait(DROPPED)
