"""The viser server's message stream to a page recovers from a lost wake-up (viewer/wakeup.py).

A real viser server and a real websocket client on 127.0.0.1. The lost wake-up is built the way the
race leaves it: the broadcast buffer's event flag set from another thread while the page's sender is
waiting on it, without waking it. Without the wake-up thread no later message reaches the page (the
state is the stuck one); with it, the next scene update arrives.
"""

from __future__ import annotations

import time

import pytest

RECV_S = 2.0          # more than WAKEUP_INTERVAL_S plus a window; the stuck stream stays silent past it


def _server_and_page(port):
    import viser
    from websockets.sync.client import connect

    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    page = connect(f"ws://127.0.0.1:{server.get_port()}", subprotocols=[f"viser-v{viser.__version__}"],
                   max_size=None)
    return server, page


def _drain(page, quiet_s=0.5) -> int:
    """Frames received until none came for quiet_s."""
    from websockets.exceptions import ConnectionClosed

    n = 0
    while True:
        try:
            page.recv(timeout=quiet_s)
            n += 1
        except (TimeoutError, ConnectionClosed):
            return n


def _lose_a_wakeup(server) -> None:
    """Set the broadcast event's flag from this thread, as the racing set() does, once the page's sender
    waits on it: the sender stays waiting with the flag set."""
    ev = server._websock_server.get_message_buffer().message_event
    deadline = time.monotonic() + 10.0
    while not (ev._waiters and not ev.is_set()):
        assert time.monotonic() < deadline, "the page's sender never waited on the broadcast event"
        time.sleep(0.01)
    ev._value = True          # the flag, not the waiters: what a set() lands as between check and wait


def _frames_after_an_update(server, page) -> int:
    server.scene.add_frame("/probe", position=(0.1, 0.2, 0.3))
    from websockets.exceptions import ConnectionClosed

    try:
        page.recv(timeout=RECV_S)
    except (TimeoutError, ConnectionClosed):
        return 0
    return 1


@pytest.mark.parametrize("wakeup", [False, True], ids=["without", "with"])
def test_a_lost_wakeup_stalls_the_stream_only_without_the_wakeup_thread(wakeup):
    """The stuck state is real (no frame in RECV_S without the wake-up) and StreamWakeup ends it."""
    from herringbone.viewer.cli import free_port
    from herringbone.viewer.wakeup import StreamWakeup

    server, page = _server_and_page(free_port("127.0.0.1", 8641 + int(wakeup)))
    guard = None
    try:
        assert _drain(page) >= 1                     # the initial state replay reached the page
        _lose_a_wakeup(server)
        if wakeup:
            guard = StreamWakeup(server)
        got = _frames_after_an_update(server, page)
        assert got == (1 if wakeup else 0), (
            "the update reached the page although the wake-up was lost" if not wakeup else
            f"the scene update never reached the page in {RECV_S} s with the wake-up thread running")
    finally:
        if guard is not None:
            guard.stop()
        page.close()
        server.stop()
