"""Fit the individual patient to a cortisol day curve measured on the current regimen, then plan
from the fitted patient — the clinic's workflow of `hpa fit` and `hpa mpc` from Python.

The day curve is docs/examples/fit-day-curve.csv (hc20 for a week, nine samples on day 7, in
nmol/L), here typed in as (day, "HH:MM", nmol/L) rows; a CSV path works the same.

    python examples/python/fit_day_curve.py
"""

import hpa

DAY_CURVE_NMOL_L = [
    (7, "07:30", 4),
    (7, "09:00", 489),
    (7, "10:00", 255),
    (7, "12:00", 130),
    (7, "13:30", 60),
    (7, "15:00", 171),
    (7, "17:00", 89),
    (7, "19:30", 27),
    (7, "22:00", 103),
]

preset = hpa.Patient("primary")
r = hpa.fit(preset, DAY_CURVE_NMOL_L, unit="nmol_l", regimen="hc20", days=7)
for name, e in r["parameters"].items():
    lo, hi = e["ci95"]
    print(f"{name} = {e['estimate']:.5g} (95 % interval {lo:.5g}-{hi:.5g}, prior median {e['prior']['median']:.5g})")
print(f"half-life {r['half_life_min']:.0f} min; RMSE {r['rmse_ug_dl']:.2f} ug/dL over {r['n_measurements']} samples")
for w in r["warnings"]:
    print("warning:", w)

patient = r["patient"]
plan = hpa.mpc(patient, 5, days=3, start_regimen="hc20")
first_day = [(c, d) for day, c, d in zip(plan["doses"]["day"], plan["doses"]["clock"], plan["doses"]["dose_mg"]) if day == 1]
print("plan for 5 ug/dL from the fitted patient, day 1:", ", ".join(f"{c} {d:g} mg" for c, d in first_day))
print(f"plan RMSE on the fitted patient {plan['summary']['rmse_ug_dl']:.2f} ug/dL")
