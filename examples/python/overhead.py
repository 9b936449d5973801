"""The time of a call from Python, to compare with the same call in Rust
(`cargo run --release -p hpa --example call_timing`): the median of 30 calls of a 6-day hc20
simulation and of a 6-day closed loop with the recommended controller, primary patient.

    python examples/python/overhead.py
"""

import statistics
import time

import hpa


def median_ms(f, n=30):
    f()
    times = []
    for _ in range(n):
        start = time.perf_counter()
        f()
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


p = hpa.Patient("primary")
print(f"simulate 6 d hc20: {median_ms(lambda: hpa.simulate(p, regimen='hc20', days=6)):.2f} ms")
print(f"mpc 6 d recommended: {median_ms(lambda: hpa.mpc(p, 10, days=6)):.2f} ms")
