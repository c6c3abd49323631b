"""The viewer's integration process (viewer/worker.py): on-demand variants are integrated in a child
process, so a call that holds the interpreter there (a Taichi kernel compile holds it for tens of
seconds) leaves the viewer's threads running; its series are the engine's bit for bit; a failure or a
dead child comes back to the request, and the next request gets a new child."""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

from herringbone.parameters.loading import load_gearset
from herringbone.parameters.run_settings import RunSettings
from herringbone.viewer.worker import IntegrationProcess, submit_integration

# math.factorial runs in C without letting other threads in: it holds its process's interpreter for
# seconds, as a Taichi compile does
HOLD = ("__import__('math').factorial(500000).bit_length()",)


def _longest_stall(call) -> tuple[float, float]:
    """(longest gap in s between the 10 ms ticks of a thread of this process, seconds) during call()."""
    gaps, stop = [], threading.Event()

    def tick():
        last = time.perf_counter()
        while not stop.is_set():
            time.sleep(0.01)
            now = time.perf_counter()
            gaps.append(now - last)
            last = now

    th = threading.Thread(target=tick)
    th.start()
    t0 = time.perf_counter()
    try:
        call()
    finally:
        stop.set()
        th.join()
    return max(gaps), time.perf_counter() - t0


def test_a_call_that_holds_the_interpreter_stalls_only_its_own_process():
    """The same call stalls this process's threads for most of its duration when run on one of its
    threads (2.3 s here), and by less than a quarter of a second when run in the integration process
    (the ticks there are late only by the host's scheduling)."""
    worker = IntegrationProcess()
    assert worker.submit(eval, "1 + 1").result(timeout=120) == 2         # the child is up
    here, t_here = _longest_stall(lambda: eval(*HOLD))
    there, t_there = _longest_stall(lambda: worker.submit(eval, *HOLD).result(timeout=120))
    assert t_here > 0.3 and here > 0.5 * t_here, (here, t_here)
    assert t_there > 0.3 and there < 0.25, (there, t_there)


def test_failures_come_back_and_a_dead_child_is_replaced():
    """An exception in the child fails its request with the child's message; a child killed in the
    middle of a request fails that request with the reason, and the next request runs in a new child."""
    worker = IntegrationProcess()
    with pytest.raises(RuntimeError, match="ZeroDivisionError"):
        worker.submit(eval, "1 / 0").result(timeout=120)
    first = worker.pid
    slow = worker.submit(eval, *HOLD)
    time.sleep(0.5)
    os.kill(first, 9)
    with pytest.raises(RuntimeError, match="the integration process ended"):
        slow.result(timeout=120)
    assert worker.submit(eval, "2 + 3").result(timeout=120) == 5
    assert worker.pid not in (None, first)


@pytest.mark.slow
def test_on_demand_series_are_the_engines_bit_for_bit():
    """One variant integrated in the integration process: its series, Poincare points and summary row
    are those of run_batch in this process, and it ran in another process."""
    from herringbone.integrate.ensemble import run_batch

    gs = load_gearset("paper2016", {"backlash_um": 10.0})
    st = RunSettings(transient_periods=20, record_periods=12)
    got = submit_integration(gs, st, 2).result(timeout=600)
    assert got.ran_in.startswith("pid ") and got.ran_in != f"pid {os.getpid()}"
    ref = run_batch([gs], st, time_series_rows=[0], decimate=2)
    assert sorted(got.series) == sorted(ref.series[0])
    for k, v in ref.series[0].items():
        np.testing.assert_array_equal(got.series[k], v)
    np.testing.assert_array_equal(got.poincare[0], ref.poincare_defl_um[0])
    assert got.row == ref.rows()[0]
