"""An asyncio event loop on a daemon thread, for synchronous callers of asyncua."""

from __future__ import annotations

import asyncio
import contextlib
import threading


def start_loop(name: str) -> tuple[asyncio.AbstractEventLoop, threading.Thread]:
    """A new event loop running on a new daemon thread."""
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_forever, name=name, daemon=True)
    thread.start()
    return loop, thread


def stop_loop(loop: asyncio.AbstractEventLoop, thread: threading.Thread, timeout: float) -> None:
    """Cancel what still runs on the loop (asyncua's session and subscription tasks), stop it,
    join its thread (at most ``timeout`` s) and close it."""

    async def cancel_the_rest() -> None:
        tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)

    if thread.is_alive():
        with contextlib.suppress(Exception):  # a loop that does not answer in time is left to the daemon thread
            asyncio.run_coroutine_threadsafe(cancel_the_rest(), loop).result(timeout)
        loop.call_soon_threadsafe(loop.stop)
        thread.join(timeout)
    if not thread.is_alive() and not loop.is_closed():
        loop.close()


__all__ = ["start_loop", "stop_loop"]
