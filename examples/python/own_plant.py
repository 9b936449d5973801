"""Step the MPC with a plant of your own: here a one-compartment model of cortisol written in
Python (oral hydrocortisone absorbed from the gut, first-order elimination, no endogenous
production), measured three times a day with assay noise. The controller is designed on the
hpa model of primary AI with hydrocortisone kinetics; the plant is not that model.

    python examples/python/own_plant.py
"""

import numpy as np

import hpa

DAYS = 4
KA, KE, KAPPA, F = 1.4 / 60, np.log(2) / 100, 2.5, 0.9  # per min, per min, ug/dL per mg, -


class OneCompartment:
    """Gut G [mg] and cortisol C [ug/dL], integrated by RK4 with 1-min steps."""

    def __init__(self, cortisol_ug_dl):
        self.g, self.c, self.t = 0.0, cortisol_ug_dl, 0.0

    def step(self, dose_mg, t_next_min):
        self.g += F * dose_mg
        f = lambda g, c: (-KA * g, KAPPA * KA * g - KE * c)  # noqa: E731
        while self.t < t_next_min:
            g, c, h = self.g, self.c, 1.0
            k1 = f(g, c)
            k2 = f(g + h / 2 * k1[0], c + h / 2 * k1[1])
            k3 = f(g + h / 2 * k2[0], c + h / 2 * k2[1])
            k4 = f(g + h * k3[0], c + h * k3[1])
            self.g += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            self.c += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            self.t += h


rng = np.random.default_rng(1)
# The default controller (the clinical design) doses at 07:30, 12:00 and 17:00 and measures on
# its hourly grid: step it at the times it asks for (`next_t_min`).
ctl = hpa.Controller(hpa.Patient("primary-hc"), 8, dose_model="oral", dose_step_mg=2.5, max_dose_mg=15)
plant = OneCompartment(cortisol_ug_dl=1.0)
measured_at = {7 * 60, 13 * 60, 19 * 60}
end_min = DAYS * 1440
doses, cortisol = [], []
t = 0.0
while t < end_min:
    # An assay reports no negative concentration (the controller refuses one).
    y = max(0.0, plant.c + rng.normal(0, 0.3)) if t % 1440 in measured_at else None
    step = ctl.step(t, y)
    if step["decision"] is not None:
        doses.append((step["decision"]["day"], step["decision"]["clock"], step["dose_mg"]))
    t_next = min(ctl.next_t_min, end_min)
    plant.step(step["dose_mg"], t_next)
    cortisol.append((t_next, plant.c))
    t = t_next

for day, total in enumerate(ctl.daily_totals_mg, start=1):
    given = " ".join(f"{c}={d:g}" for (dd, c, d) in doses if dd == day)
    print(f"day {day}: {given}  total {total:g} mg")
last = np.array([c for (tt, c) in cortisol if tt > end_min - 1440])
print(f"last day: mean cortisol {last.mean():.2f} ug/dL, range {last.min():.2f}-{last.max():.2f}")
assert all(d <= 15 and d % 2.5 == 0 for (_, _, d) in doses)
assert all(15 <= t <= 25 for t in ctl.daily_totals_mg)
