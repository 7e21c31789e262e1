"""What the runs of one process share: built CasADi functions and results of pure computations.

Building a run's solvers is most of its set-up, and a study worker or the service builds the
same ones again and again (the same case, another seed). Here each is built once per process,
keyed by a hash of its symbolic content (:func:`content_key`), so two problems that differ in
any expression, constant or option never share.

A solver's ``stats()`` describe the last call of that instance, so an instance is lent to one
caller at a time (:class:`Pool`); two threads solving the same problem get two instances.
"""

from __future__ import annotations

import hashlib
import threading
import weakref
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterator
from contextlib import contextmanager
from typing import Generic, TypeVar

T = TypeVar("T")


def content_key(*parts) -> str:
    """A stable hash of CasADi functions (their serialization) and plain values (their repr)."""
    digest = hashlib.sha256()
    for part in parts:
        text = part.serialize() if hasattr(part, "serialize") else repr(part)
        digest.update(text.encode() if isinstance(text, str) else text)
        digest.update(b"\0")
    return digest.hexdigest()[:24]


class Pool(Generic[T]):
    """Instances of one solver, each lent to one caller at a time.

    Args:
        build: makes a new instance (called without any lock of the pool held).
    """

    def __init__(self, build: Callable[[], T]):
        self._build = build
        self._free: list[T] = []
        self._lock = threading.Lock()
        self._generation = 0

    @contextmanager
    def lend(self) -> Iterator[T]:
        with self._lock:
            instance = self._free.pop() if self._free else None
            generation = self._generation
        if instance is None:
            instance = self._build()
        try:
            yield instance
        finally:
            with self._lock:
                if generation == self._generation:  # not made obsolete by a new builder meanwhile
                    self._free.append(instance)

    def rebuild_with(self, build: Callable[[], T]) -> None:
        """Make instances with ``build`` from now on (e.g. once a compiled library is ready)."""
        with self._lock:
            self._build = build
            self._free.clear()
            self._generation += 1

    def prime(self, instance: T) -> None:
        """Add an instance built by the caller (so a pool's first solver is built eagerly)."""
        with self._lock:
            self._free.append(instance)


_REGISTRIES: weakref.WeakSet[Registry] = weakref.WeakSet()


def clear_all() -> None:
    """Forget everything shared so far (tests; a process that must rebuild from scratch)."""
    for registry in list(_REGISTRIES):
        registry.clear()


class Registry(Generic[T]):
    """A bounded, thread-safe map from content keys to shared objects (least recently used out)."""

    def __init__(self, capacity: int):
        self.capacity = capacity
        self._items: OrderedDict[Hashable, T] = OrderedDict()
        self._lock = threading.Lock()
        _REGISTRIES.add(self)

    def get(self, key: Hashable) -> T | None:
        with self._lock:
            value = self._items.get(key)
            if value is not None:
                self._items.move_to_end(key)
            return value

    def put(self, key: Hashable, value: T) -> T:
        """Store ``value`` unless the key is there already; return the stored one."""
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
            self._items[key] = value
            while len(self._items) > self.capacity:
                self._items.popitem(last=False)
            return value

    def get_or_create(self, key: Hashable, create: Callable[[], T]) -> T:
        value = self.get(key)
        return value if value is not None else self.put(key, create())

    def clear(self) -> None:
        with self._lock:
            self._items.clear()

    def __len__(self) -> int:
        return len(self._items)
