"""Long calls release the GIL."""

import os
import threading
import time

import pytest

import hpa

P = hpa.Patient("primary")


def work(window=None):
    t0 = time.perf_counter()
    # Long enough (0.2-0.6 s here) that the stamps of the other thread can be counted.
    hpa.simulate(P, regimen="hc20", days=365, sample_min=60)
    if window is not None:
        window.extend([t0, time.perf_counter()])


def test_python_runs_while_a_simulation_runs():
    # With the GIL held by the call, this thread could not run while the call runs.
    window = []
    t = threading.Thread(target=work, args=(window,))
    stamps, count = [], 0
    t.start()
    while t.is_alive():
        count += 1
        if count % 256 == 0:
            stamps.append(time.perf_counter())
    t0, t1 = window
    assert t1 - t0 > 0.05, "the simulation is too short to tell"
    inside = [s for s in stamps if t0 < s < t1]
    # Stamps spread over the call, not only at its ends.
    assert len(inside) > 100, (len(inside), t1 - t0)
    middle = [s for s in inside if t0 + 0.25 * (t1 - t0) < s < t1 - 0.25 * (t1 - t0)]
    assert len(middle) > 20, len(middle)


def run_two_threads():
    windows = [[], []]
    threads = [threading.Thread(target=work, args=(w,)) for w in windows]
    start = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return time.perf_counter() - start, windows


def test_two_simulations_in_two_threads_run_at_the_same_time():
    # With the GIL held for a whole call, the second call could only start after the first.
    _, ((a0, a1), (b0, b1)) = run_two_threads()
    overlap = min(a1, b1) - max(a0, b0)
    assert overlap > 0.5 * min(a1 - a0, b1 - b0), (a0, a1, b0, b1)


def test_two_threads_run_two_simulations_faster_than_one_after_the_other():
    # Wall time shows the parallelism only when two cores are free for it.
    if os.getloadavg()[0] > (os.cpu_count() or 1) - 1.5:
        pytest.skip(f"load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores: no two free cores to time")

    def sequential():
        start = time.perf_counter()
        work()
        work()
        return time.perf_counter() - start

    # Best of five, and a generous margin: perfect overlap on 2 free cores gives 0.5.
    ratios = []
    for _ in range(5):
        ratios.append(run_two_threads()[0] / sequential())
        if ratios[-1] < 0.85:
            break
    assert min(ratios) < 0.85, ratios
