"""Keeps the viser server's outgoing message streams awake.

viser sends each connected page a stream of message windows from a buffer (one broadcast buffer for the
scene and the GUI, one buffer per page for its camera). A buffer wakes its senders with an
``asyncio.Event``, which viser 1.1 also sets from the thread that queues the message (our animation
loop, the GUI callbacks, the integration threads). ``asyncio.Event`` is not thread-safe: if that
``set()`` runs between a sender's check of the flag and its registration as a waiter, the flag stays
set with the sender still waiting, and every later ``set()`` is a no-op because the flag is already
set. The stream then stops for good: the page keeps answering (its own camera buffer still flows) but
never sees another scene or GUI update. It happens at random, more often on a busy host.

:class:`StreamWakeup` removes the stuck state: a few times a second it asks the server's event loop,
on the loop's own thread where ``asyncio.Event`` is safe, to clear and set again every buffer's event
that is set. Setting it there wakes every waiting sender; a buffer that is not stuck is left as it
was (a set flag stays set, a clear one is not touched). A stuck stream is thus late by at most one
interval instead of forever. It reads viser's buffers through the server's internal attributes
(``viser>=1.1,<1.2``, pinned in ``pyproject.toml``); ``tests/test_viewer_wakeup.py`` builds the stuck
state on a real server with a real websocket client and checks both that it is stuck without the
wake-up and that it recovers with it.
"""

from __future__ import annotations

import threading

WAKEUP_INTERVAL_S = 0.25


def _buffers(server) -> list:
    """The message buffers of a running viser server: the broadcast one and one per connected page."""
    ws = server._websock_server
    out = [ws.get_message_buffer()]
    out.extend(state.message_buffer for state in list(ws._client_state_from_id.values()))
    return out


def _rewake(server) -> None:
    """On the event loop's thread: clear and set every set event, which resolves its stuck waiters."""
    for buf in _buffers(server):
        ev = buf.message_event
        if ev.is_set():
            ev.clear()
            ev.set()


class StreamWakeup:
    """A daemon thread that schedules :func:`_rewake` on ``server``'s event loop every ``interval_s``."""

    def __init__(self, server, interval_s: float = WAKEUP_INTERVAL_S):
        self._server = server
        self._interval_s = interval_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="viser-wakeup", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        loop = self._server.get_event_loop()
        while not self._stop.wait(self._interval_s):
            try:
                loop.call_soon_threadsafe(_rewake, self._server)
            except RuntimeError:       # the loop is closed: the server has stopped
                return

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


__all__ = ["WAKEUP_INTERVAL_S", "StreamWakeup"]
