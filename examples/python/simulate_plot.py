"""Simulate a patient with primary adrenal insufficiency, untreated and on hydrocortisone 20 mg/day
(12/4/4 mg at 08:00/14:00/20:00), and plot cortisol on day 6 with matplotlib.

    python examples/python/simulate_plot.py [out.png]
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import hpa  # noqa: E402

out = sys.argv[1] if len(sys.argv) > 1 else "cortisol.png"
patient = hpa.Patient("primary-hc")
fig, ax = plt.subplots(figsize=(8, 4))
for regimen in ["none", "hc20", "hc25"]:
    run = hpa.simulate(patient, regimen=regimen, days=6, dose_model="oral")
    day6 = run["t_min"] >= 5 * 1440
    hours = (run["t_min"][day6] - 5 * 1440) / 60
    ax.plot(hours, run["cortisol"][day6], label=regimen)
    print(f"{regimen:>5}: day-6 cortisol {run['cortisol'][day6].min():.2f}-{run['cortisol'][day6].max():.2f} ug/dL")
ax.axhspan(3, 25, color="0.9", label="normal range")
ax.set(xlabel="clock time on day 6 [h]", ylabel="cortisol [µg/dL]", title="primary AI, oral hydrocortisone")
ax.legend()
fig.savefig(out, dpi=100)
print(f"wrote {out}")
