"""The stepping controller driven from Python."""

import numpy as np
import pytest

import hpa


def closed_loop_by_hand(patient, reference, days, **settings):
    """The closed loop of `hpa mpc`, composed in Python from Controller and Plant."""
    ctl = hpa.Controller(patient, reference, **settings)
    plant = hpa.Plant(patient, dose_model=settings.get("dose_model"))
    ts, end = ctl.ts_min, days * 1440.0
    decisions = []
    t = 0.0
    while t < end:
        # Measured on the Ts grid; the clinical design's doses may lie between its samples.
        step = ctl.step(t, plant.cortisol_ug_dl if t % ts == 0 else None)
        if step["decision"] is not None:
            decisions.append(step["decision"])
        t_next = min(ctl.next_t_min, end)
        plant.step(step["dose_mg"], t_next)
        t = t_next
    return ctl, plant, decisions


@pytest.mark.parametrize(
    "preset,reference,settings",
    [
        ("primary", 10, dict(preset="paper")),
        ("secondary", "sin", dict(preset="recommended")),
        ("primary-hc", 8, dict(dose_model="oral", dose_step_mg=2.5)),  # the clinical default
        ("primary-hc", "healthy", dict(dose_times="07:15,12:45,16:30", bedtime="22:00")),
    ],
)
def test_stepped_by_hand_equals_mpc(preset, reference, settings):
    p = hpa.Patient(preset)
    ctl, plant, decisions = closed_loop_by_hand(p, reference, 3, **settings)
    run = hpa.mpc(p, reference, days=3, **settings)
    assert [d["dose_mg"] for d in decisions] == list(run["doses"]["dose_mg"])
    assert [d["clock"] for d in decisions] == run["doses"]["clock"]
    assert sum(d["dose_mg"] for d in decisions) > 0
    assert ctl.daily_totals_mg == run["summary"]["daily_totals_mg"]
    tr = plant.trajectory()
    n = len(tr["t_min"])  # the plant's minutes so far: all but the last sample of the run
    for c in ["t_min", "crh", "acth", "cortisol", "dose_mg"]:
        np.testing.assert_allclose(tr[c], run["trajectory"][c][:n], rtol=1e-12, atol=0)


def test_a_dose_taken_other_than_recommended_is_followed():
    p = hpa.Patient("primary")
    ctl = hpa.Controller(p, 10, preset="recommended")
    plant = hpa.Plant(p)
    taken = []
    for k in range(48):
        t = k * 60.0
        s = ctl.step(t, plant.cortisol_ug_dl)
        dose = s["dose_mg"]
        if dose > 0 and not taken:
            dose = 0.0  # the first dose is skipped
            ctl.record_dose(dose)
        if s["decision"] is not None:
            taken.append(dose)
        plant.step(dose, t + 60.0)
    assert taken[0] == 0.0 and sum(taken) > 0
    assert ctl.daily_totals_mg == [sum(taken[:3]), sum(taken[3:])]
    assert all(t <= 30.0 for t in ctl.daily_totals_mg)
    # After a skipped morning dose the controller gives more later that day than it does on a
    # day when the morning dose was taken.
    assert sum(taken[1:3]) > sum(taken[4:6])


def test_decision_estimate_and_events():
    ctl = hpa.Controller(hpa.Patient("primary"), 15, preset="paper")
    assert not ctl.feasible
    (e,) = ctl.design_events
    assert e["kind"] == "infeasible_reference" and "11.1" in e["message"]
    assert abs(ctl.highest_sustainable_ug_dl - 11.14) < 0.05
    s = ctl.step(0.0, 3.0)
    assert s["decision"] is None and s["dose_mg"] == 0.0 and s["events"] == []
    assert s["estimate"]["t_min"] == 0.0 and np.isfinite(s["estimate"]["cortisol_ug_dl"])
    for k in range(1, 9):
        s = ctl.step(60.0 * k, None)
    d = s["decision"]
    assert d["clock"] == "08:00" and d["day"] == 1 and d["dose_mg"] == 15.0
    # The paper's controller rounds the QP's optimum to the nearest 5 mg (then the guard).
    assert abs(d["continuous_mg"] - d["dose_mg"]) <= 2.5 and not d["fallback"]
    assert d["qp_status"] == "solved" and d["qp_iterations"] >= 0
    assert ctl.next_t_min == 540.0 and ctl.is_dosing_time(840.0) and not ctl.is_dosing_time(900.0)
    # Solved on its guessed active set (no interior-point iterations) or by Clarabel.
    assert ctl.stats["solves"] == 1
    assert ctl.stats["active_set_solves"] == int(d["qp_iterations"] == 0)


def test_stepping_out_of_order_or_a_bad_dose_is_an_error():
    ctl = hpa.Controller(hpa.Patient("secondary"), 10, preset="recommended")
    with pytest.raises(ValueError, match="next sample is at 0 min"):
        ctl.step(60.0)
    with pytest.raises(ValueError, match="before the first step"):
        ctl.record_dose(5.0)
    ctl.step(0.0, 5.0)
    with pytest.raises(ValueError, match="dose taken"):
        ctl.record_dose(-1.0)
    with pytest.raises(ValueError, match="measured cortisol"):
        ctl.step(60.0, float("nan"))
    # A refused measurement (NaN, negative) leaves the clock where it was: the retry works.
    with pytest.raises(ValueError, match="cannot be negative"):
        ctl.step(60.0, -2.0)
    assert ctl.next_t_min == 60.0
    ctl.step(60.0, 5.0)
    assert ctl.next_t_min == 120.0
    plant = hpa.Plant(hpa.Patient("secondary"))
    with pytest.raises(ValueError, match="whole number of minutes"):
        plant.step(0.0, 0.5)
