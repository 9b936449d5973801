"""Long calls release the GIL."""

import threading
import time

import hpa

P = hpa.Patient("primary")


def work(window=None):
    t0 = time.perf_counter()
    hpa.simulate(P, regimen="hc20", days=40, sample_min=60)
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


def test_two_threads_run_two_simulations_faster_than_one_after_the_other():
    def timed(parallel):
        start = time.perf_counter()
        if parallel:
            threads = [threading.Thread(target=work) for _ in range(2)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
        else:
            work()
            work()
        return time.perf_counter() - start

    # Best of three, and a generous margin: on 2 busy cores perfect overlap gives 0.5.
    ratios = []
    for _ in range(3):
        ratios.append(timed(True) / timed(False))
        if ratios[-1] < 0.85:
            break
    assert min(ratios) < 0.85, ratios
