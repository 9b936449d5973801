"""Bad input raises an exception that names the Python keyword (or the file and line), never a
command-line flag."""

import pickle

import pytest

import hpa
from conftest import ROOT

DAY_CURVE = ROOT / "docs" / "examples" / "fit-day-curve.csv"


@pytest.mark.parametrize(
    "call,message",
    [
        (lambda p: hpa.simulate(p, days=0), "days=0: expected a whole number of days from 1 to 730"),
        (lambda p: hpa.simulate(p, regimen="08:00=x"), "regimen=item `08:00=x`: `x` is not a number of mg"),
        (lambda p: hpa.simulate(p, doses=[(1, "08:00", 5), (9, "08:00", 5)], days=2),
         "doses[1]: day 9 lies outside the 2 days of the run: expected a day from 1 to 2"),
        (lambda p: hpa.simulate(p, doses=[(1, "25:00", 5)]), "doses[0]: `25:00`; expected HH:MM between 00:00 and 23:59"),
        (lambda p: hpa.simulate(p, sample_min=-1), "sample_min=-1 min; expected a sample interval > 0 min"),
        (lambda p: hpa.simulate(p, dose_model="iv"), "dose_model=`iv`; expected bolus or oral"),
        (lambda p: hpa.mpc(p, 10, horizon=0), "horizon="),
        (lambda p: hpa.mpc(p, 10, preset="recommended", dose_times="08:30"),
         "dose_times=08:30 is not on the 60-min sample grid"),
        (lambda p: hpa.mpc(p, 10, dose_times="08:30"), "dose_times=1 of the dosing times lie at or before 19:00"),
        (lambda p: hpa.mpc(p, 10, daily_max_mg=30), "daily_max_mg=30 mg is above the guideline's 25 mg/day"),
        (lambda p: hpa.mpc(p, 10, preset="paper", waking="08:00-20:00"), "waking=a setting of the clinical preset"),
        (lambda p: hpa.mpc(p, 10, overrides=["bedtime"]), "overrides=`bedtime`; expected one of daily-min"),
        (lambda p: hpa.mpc(p, 10, horizon=20), "horizon=a setting of the QP presets"),
        (lambda p: hpa.mpc(p, 10, max_low_risk=0.2), "max_low_risk=a limit on a fit's posterior draws"),
        (lambda p: hpa.mpc(p, 500), "reference=500 µg/dL; expected a cortisol level from 0 to 100"),
        (lambda p: hpa.mpc(p, 1.0), "reference=a goal with a daily mean of 1 µg/dL is below the physiological floor"),
        (lambda p: hpa.mpc(p, "high"), "reference=`high`: expected a level in µg/dL"),
        (lambda p: hpa.mpc(p, 10, start_regimen="8am"), "start_regimen=item `8am`"),
        (lambda p: hpa.next(p, 10), "no history: give doses= or measurements= or now="),
        (lambda p: hpa.next(p, 10, now="0,08:00"), "now=`0,08:00`: expected DAY,HH:MM"),
        (lambda p: hpa.fit(p, DAY_CURVE, days=7), "no dose history: give regimen= or doses="),
        (lambda p: hpa.fit(p, DAY_CURVE, regimen="hc20", days=7, assay_cv=3),
         "assay_cv=3; expected a coefficient of variation from 0.005"),
        (lambda p: hpa.fit(p, DAY_CURVE, regimen="hc20", days=7, fit=["w3", "w3"]), "fit=`w3` is named twice"),
        (lambda p: hpa.fit(p, DAY_CURVE, regimen="hc20", days=5), "lies outside the 5-day dose history"),
        (lambda p: hpa.compare(p, []), "regimens=none given: expected at least one regimen"),
        (lambda p: hpa.compare(p, ["hc20", "hc30"]), "regimens[1]: item `hc30`"),
        (lambda p: hpa.trial("primary", patients=0, seed=1, policies=["hc20"]), "patients=0: expected at least 1 patient"),
        (lambda p: hpa.trial("primary", patients=2, seed=1, policies=["hc20"], shard=(3, 2)), "shard=3/2: expected K/N"),
        (lambda p: hpa.trial("primary", patients=2, seed=1, policies=["hc30"]), "policies[0]: `hc30`: expected hc20, hc25"),
        (lambda p: hpa.trial("tertiary", patients=2, seed=1, policies=["hc20"]), "population=`tertiary`: expected one of"),
        (lambda p: hpa.trial("primary", patients=-1, seed=1, policies=["hc20"]), "patients=-1: is negative"),
        (lambda p: hpa.trial("primary", patients=2**70, seed=1, policies=["hc20"]), "patients=1180591620717411303424: is far too large"),
        (lambda p: hpa.trial("primary", patients=2, seed=-1, policies=["hc20"]), "seed=-1: is negative"),
        (lambda p: hpa.trial("primary", patients=2, seed=1, policies=["hc20"], threads=-1), "threads=-1: is negative"),
        (lambda p: hpa.trial("primary", patients=2, seed=1, policies=["hc20"], shard=(-1, 2)), "shard[0]=-1: is negative"),
    ],
)
def test_errors_name_the_keyword(call, message):
    with pytest.raises(ValueError) as e:
        call(hpa.Patient("primary"))
    assert message in str(e.value)
    assert "--" not in str(e.value), str(e.value)


def test_a_file_is_named_by_its_path_and_line(tmp_path):
    doses = tmp_path / "d.csv"
    doses.write_text("day,time,dose_mg\n1,08:00,5\n9,08:00,5\n")
    with pytest.raises(ValueError, match=r"d\.csv, line 3: day 9 lies outside the 2 days"):
        hpa.simulate(hpa.Patient("primary"), doses=doses, days=2)
    with pytest.raises(OSError, match="cannot read dose file"):
        hpa.simulate(hpa.Patient("primary"), doses=tmp_path / "missing.csv")


def test_bad_patient_and_parameters(tmp_path):
    with pytest.raises(ValueError, match="`sick` is not a preset"):
        hpa.Patient("sick")
    with pytest.raises(ValueError, match="unknown parameter `k9`"):
        hpa.Patient("primary", k9=1.0)
    with pytest.raises(ValueError, match=r"parameter `rho` = 2 is invalid"):
        hpa.Patient("primary").with_params(rho=2.0)
    with pytest.raises(TypeError, match="must be a number"):
        hpa.Patient("primary", k2="big")
    bad = tmp_path / "bad.toml"
    bad.write_text("k2 = 'x'\n")
    with pytest.raises(ValueError, match=r"bad\.toml: parameter `k2` must be a number"):
        hpa.Patient("primary", params=bad)
    with pytest.raises(OSError, match="cannot read parameter file"):
        hpa.Patient("primary", params=tmp_path / "missing.toml")


def test_a_numerical_failure_names_the_changed_parameter():
    with pytest.raises(RuntimeError, match=r"`k0` = 1e300 \(preset 0.12885\) is furthest"):
        hpa.simulate(hpa.Patient("secondary", k0=1e300, kappa=0.9), regimen="hc20", days=1, sample_min=60)


def test_a_count_of_another_type_is_a_type_error_naming_it():
    for bad in (2.5, "3", True):
        with pytest.raises(TypeError, match="patients=.*: expected a whole number"):
            hpa.trial("primary", patients=bad, seed=1, policies=["hc20"])
    with pytest.raises(TypeError, match="population=None: expected a population name"):
        hpa.trial(None, patients=2, seed=1, policies=["hc20"])


def test_keywords_that_do_not_exist_are_type_errors():
    p = hpa.Patient("primary")
    with pytest.raises(TypeError, match="horizont"):
        hpa.mpc(p, 10, horizont=3)
    with pytest.raises(TypeError, match="out"):
        hpa.simulate(p, out="x.csv")
    with pytest.raises(TypeError, match="days"):
        hpa.Controller(p, 10, days=3)
    with pytest.raises(TypeError):
        hpa.simulate(p, days="six")


def test_a_patient_pickles_with_its_parameters():
    p = hpa.Patient("secondary-hc", k2=0.001, delta=70.0)
    q = pickle.loads(pickle.dumps(p))
    assert q.preset == "secondary-hc" and q.params == p.params
    table = {r["name"]: r for r in p.parameter_table()}
    assert table["delta"]["unit"] == "min" and table["k2"]["value"] == 0.001
    assert p.default_dose_model == "oral" and hpa.Patient("primary").default_dose_model == "bolus"
