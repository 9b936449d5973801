"""The formulations from Python: `simulate(formulation=, rates=)` and `compare(formulations=)` give
the numbers of `hpa simulate --formulation` and `hpa compare --formulations`, and a bad value is
refused naming its keyword."""

import csv
import io
import re

import numpy as np
import pytest

import hpa
from conftest import read_csv, run_cli

COLUMNS = ["t_min", "crh", "acth", "cortisol", "cortisol_free", "circadian", "dose_mg"]
PROGRAM = [("00:00", "08:00", 1.2), ("19:00", "24:00", 0.4)]


def write_program(path, rows):
    path.write_text("start,end,mg_per_h\n" + "".join(f"{a},{b},{r}\n" for a, b, r in rows))
    return path


def assert_same(py, cli):
    for c in COLUMNS:
        a, b = np.asarray(py[c]), cli[c]
        assert a.shape == b.shape, c
        assert np.array_equal(a, b), c


@pytest.mark.parametrize(
    "flags",
    [
        dict(regimen="07:00=20,12:00=5", formulation="plenadren"),
        dict(regimen="07:00=10,23:00=10", formulation="efmody"),
        dict(regimen="hc20", formulation="ir"),
    ],
)
def test_simulate_a_formulation_equals_the_cli(hpa_bin, flags):
    py = hpa.simulate(hpa.Patient("primary-hc"), days=2, **flags)
    cli = read_csv(
        run_cli(hpa_bin, "simulate", "--patient", "primary-hc", "--days", 2, "--regimen", flags["regimen"],
                "--formulation", flags["formulation"]).stdout
    )
    assert_same(py, cli)


def test_the_pump_from_rows_and_from_a_file_equals_the_cli(hpa_bin, tmp_path):
    program = write_program(tmp_path / "rates.csv", PROGRAM)
    rows = hpa.simulate(hpa.Patient("primary-hc"), days=2, regimen="07:00=2", formulation="pump", rates=PROGRAM)
    from_file = hpa.simulate(hpa.Patient("primary-hc"), days=2, regimen="07:00=2", formulation="pump", rates=program)
    cli = read_csv(
        run_cli(hpa_bin, "simulate", "--patient", "primary-hc", "--days", 2, "--regimen", "07:00=2",
                "--formulation", "pump", "--rates", program).stdout
    )
    assert_same(rows, cli)
    assert_same(from_file, cli)
    # The program acts: above the bolus alone before the morning.
    bolus_only = hpa.simulate(hpa.Patient("primary-hc"), days=2, regimen="07:00=2")
    at = 1440 + 360
    assert rows["cortisol"][at] > bolus_only["cortisol"][at] + 3


def test_compare_formulations_gives_the_cli_table(hpa_bin):
    names = ["ir", "plenadren", "efmody", "pump"]
    r = hpa.compare(hpa.Patient("primary-hc"), formulations=names)
    text = run_cli(hpa_bin, "compare", "--patient", "primary-hc", "--formulations", ",".join(names)).stdout
    table = list(csv.DictReader(io.StringIO(text)))
    assert [row["formulation"] for row in r["rows"]] == names
    assert r["patient"] == "primary-hc" and r["goal"]["kind"] == "healthy" and r["days"] == 3
    digits = {"waking_time_below_3": 4, "time_below_zone": 4, "time_above_zone": 4,
              "min_waking_cortisol_ug_dl": 3, "cortisol_0700_ug_dl": 3, "cost": 5}
    for py, cli in zip(r["rows"], table):
        assert py["plan"] == cli["plan"]
        assert py["daily_mg"] == float(cli["daily_mg"])
        assert py["intakes_per_day"] == int(cli["intakes_per_day"])
        assert str(py["below_3_at_0700"]).lower() == cli["below_3_at_0700"]
        for k, d in digits.items():
            assert f"{py[k]:.{d}f}" == cli[k], k
        assert sum(i["dose_mg"] for i in py["intakes"]) <= py["daily_mg"] + 1e-9
    assert r["rows"][3]["rates"] and not r["rows"][3]["intakes"]


def test_compare_formulations_against_a_goal_given(hpa_bin):
    r = hpa.compare(hpa.Patient("primary-hc"), formulations=["efmody"], reference=10)
    text = run_cli(hpa_bin, "compare", "--patient", "primary-hc", "--formulations", "efmody",
                   "--reference", "10").stdout
    cli = next(csv.DictReader(io.StringIO(text)))
    assert r["rows"][0]["plan"] == cli["plan"]
    assert f"{r['rows'][0]['cost']:.5f}" == cli["cost"]


@pytest.mark.parametrize(
    "kwargs,keyword",
    [
        (dict(formulation="xr"), "formulation"),
        (dict(formulation="plenadren", regimen="07:00=7.5"), "formulation"),
        (dict(formulation="pump"), "rates"),
        (dict(rates=PROGRAM), "rates"),
        (dict(formulation="pump", rates=[("00:00", "25:00", 1.0)]), "rates[0]"),
        (dict(formulation="pump", rates=[("00:00", "08:00", 1.0), ("07:00", "09:00", 1.0)]), "rates"),
    ],
)
def test_simulate_refuses_naming_the_keyword(kwargs, keyword):
    kwargs.setdefault("regimen", "07:00=20")
    with pytest.raises(ValueError, match="^" + re.escape(keyword)):
        hpa.simulate(hpa.Patient("primary-hc"), days=1, **kwargs)


def test_rates_of_the_wrong_type_are_a_type_error():
    with pytest.raises(TypeError, match="^rates: expected"):
        hpa.simulate(hpa.Patient("primary-hc"), formulation="pump", rates=[1, 2, 3])


@pytest.mark.parametrize(
    "kwargs,keyword",
    [
        (dict(formulations=["ir", "xr"]), "formulations"),
        (dict(formulations=["ir", "ir"]), "formulations"),
        (dict(formulations=["ir"], regimens=["hc20"]), "regimens"),
        (dict(formulations=["ir"], days=3), "days"),
        (dict(formulations=["ir"], dose_model="oral"), "dose_model"),
        (dict(formulations=["ir"], as_frame=True), "as_frame"),
        (dict(formulations=[]), "formulations"),
    ],
)
def test_compare_formulations_refuses_naming_the_keyword(kwargs, keyword):
    with pytest.raises(ValueError, match=rf"^{keyword}"):
        hpa.compare(hpa.Patient("primary-hc"), **kwargs)


def test_compare_needs_regimens_or_formulations():
    with pytest.raises(TypeError, match="^regimens: none given"):
        hpa.compare(hpa.Patient("primary-hc"))
