"""The time of a call from Python, to compare with the same call in Rust
(`cargo run --release -p hpa --example call_timing`): the median of 30 calls of a 6-day hc20
simulation and of a 6-day closed loop with the recommended controller, primary patient: the
process's CPU time per call over 50 calls (other processes on a busy machine do not count) and the
median wall time.

    python examples/python/overhead.py
"""

import statistics
import time

import hpa


def time_ms(f, n=50):
    f()
    times = []
    cpu0 = time.process_time()
    for _ in range(n):
        start = time.perf_counter()
        f()
        times.append((time.perf_counter() - start) * 1e3)
    return (time.process_time() - cpu0) * 1e3 / n, statistics.median(times)


p = hpa.Patient("primary")
for name, f in [
    ("simulate 6 d hc20", lambda: hpa.simulate(p, regimen="hc20", days=6)),
    ("mpc 6 d recommended", lambda: hpa.mpc(p, 10, days=6)),
]:
    cpu, wall = time_ms(f)
    print(f"{name}: CPU {cpu:.2f} ms per call, median wall {wall:.2f} ms")
