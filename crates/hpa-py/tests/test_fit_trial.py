"""hpa.fit and hpa.trial against the `hpa fit` and `hpa trial` binaries on the same input."""

import csv
import math
import re

import numpy as np
import pytest

import hpa
from conftest import ROOT, read_json, run_cli

DAY_CURVE = ROOT / "docs" / "examples" / "fit-day-curve.csv"


def day_curve_rows():
    """The example day curve as (day, "HH:MM", nmol/L) tuples."""
    with open(DAY_CURVE) as f:
        return [(int(r["day"]), r["time"], float(r["cortisol_nmol_l"])) for r in csv.DictReader(f)]


def assert_fit_equal(py, cli, tol=1e-12):
    assert set(cli) <= set(py)
    for name, e in cli["parameters"].items():
        got = py["parameters"][name]
        for k in ("estimate", "se", "rse_percent"):
            assert math.isclose(got[k], e[k], rel_tol=tol, abs_tol=0), (name, k)
        assert np.allclose(got["ci95"], e["ci95"], rtol=tol, atol=0)
    for k in ("half_life_min", "objective", "rmse_ug_dl"):
        assert math.isclose(py[k], cli[k], rel_tol=tol, abs_tol=0), k
    for k in ("n_measurements", "converged", "warnings"):
        assert py[k] == cli[k], k
    assert list(py["correlation"]) == list(cli["correlation"])
    for name, row in cli["correlation"].items():
        assert py["correlation"][name] == pytest.approx(row, rel=tol, abs=0), name
    assert [(r["day"], r["time"]) for r in py["residuals"]] == [(r["day"], r["time"]) for r in cli["residuals"]]
    for a, b in zip(py["residuals"], cli["residuals"]):
        for k in ("t_min", "measured_ug_dl", "predicted_ug_dl", "population_ug_dl"):
            assert math.isclose(a[k], b[k], rel_tol=tol, abs_tol=1e-300), k


@pytest.fixture(scope="module")
def cli_fit(hpa_bin, tmp_path_factory):
    out = tmp_path_factory.mktemp("fit") / "fitted"
    p = run_cli(
        hpa_bin, "fit", "--patient", "primary", "--regimen", "hc20", "--days", 7,
        "--measurements", DAY_CURVE, "--out", out, check=False,
    )
    assert p.returncode in (0, 3), p.stderr
    return read_json(out / "fit.json"), (out / "patient.toml").read_text()


def test_fit_of_a_file_equals_the_cli(cli_fit):
    cli, _ = cli_fit
    py = hpa.fit(hpa.Patient("primary"), DAY_CURVE, regimen="hc20", days=7)
    assert_fit_equal(py, cli)


def test_fit_of_rows_equals_the_cli_and_gives_the_fitted_patient(cli_fit):
    cli, toml_text = cli_fit
    py = hpa.fit(hpa.Patient("primary"), day_curve_rows(), unit="nmol_l", regimen="hc20", days=7, fit=["w3", "kappa"])
    assert_fit_equal(py, cli)
    fitted = py["patient"]
    assert isinstance(fitted, hpa.Patient) and fitted.preset == "primary"
    for line in toml_text.splitlines():
        if line and not line.startswith("#"):
            name, value = line.split("#")[0].split("=")
            assert fitted.params[name.strip()] == float(value)
    # The same values in µg/dL (1 µg/dL = 27.59 nmol/L) read to the same measurements.
    ug = [(d, t, v / 27.59) for d, t, v in day_curve_rows()]
    py_ug = hpa.fit(hpa.Patient("primary"), ug, unit="ug_dl", regimen="hc20", days=7)
    for a, b in zip(py_ug["residuals"], cli["residuals"]):
        assert math.isclose(a["measured_ug_dl"], b["measured_ug_dl"], rel_tol=1e-12)


def test_fit_of_a_changed_patient_equals_the_cli_with_a_params_file(hpa_bin, tmp_path):
    params = tmp_path / "p.toml"
    params.write_text("kappa = 2.5\n")
    out = tmp_path / "f"
    p = run_cli(
        hpa_bin, "fit", "--patient", "primary", "--params", params, "--regimen", "hc20", "--days", 7,
        "--measurements", DAY_CURVE, "--assay-cv", 0.15, "--fit", "w3,kappa", "--out", out, check=False,
    )
    assert p.returncode in (0, 3), p.stderr
    py = hpa.fit(hpa.Patient("primary", kappa=2.5), DAY_CURVE, regimen="hc20", days=7, assay_cv=0.15)
    assert_fit_equal(py, read_json(out / "fit.json"))


def test_fit_bad_rows_and_units():
    rows = day_curve_rows()
    with pytest.raises(ValueError, match="unit="):
        hpa.fit(hpa.Patient("primary"), rows, regimen="hc20", days=7)
    with pytest.raises(ValueError, match="unit=`mmol`"):
        hpa.fit(hpa.Patient("primary"), rows, unit="mmol", regimen="hc20", days=7)
    with pytest.raises(ValueError, match=r"measurements\[1\]: cortisol -1"):
        hpa.fit(hpa.Patient("primary"), [rows[0], (7, "09:00", -1.0)], unit="nmol_l", regimen="hc20", days=7)
    with pytest.raises(ValueError, match=r"measurements\[0\]: day 9 lies outside the 7-day dose history"):
        hpa.fit(hpa.Patient("primary"), [(9, "08:00", 300.0)] + rows, unit="nmol_l", regimen="hc20", days=7)
    with pytest.raises(ValueError, match="no dose history"):
        hpa.fit(hpa.Patient("primary"), DAY_CURVE, days=7)
    with pytest.raises(TypeError, match="out"):
        hpa.fit(hpa.Patient("primary"), DAY_CURVE, regimen="hc20", out="x")
    with pytest.raises(TypeError, match="measurements: expected"):
        hpa.fit(hpa.Patient("primary"), [1, 2], unit="ug_dl", regimen="hc20")


TRIAL = dict(patients=5, seed=3, policies=["hc20", "regimen:07:00=10,12:00=5,17:00=5", "recommended"], days=2)


def trial_argv(out, patients, seed, policies, days, **extra):
    argv = ["trial", "--population", "primary", "--patients", patients, "--seed", seed, "--days", days]
    for p in policies:
        argv += ["--policy", p]
    for k, v in extra.items():
        argv += [f"--{k.replace('_', '-')}", v]
    return argv + ["--out", out]


def assert_table_equals_csv(py, path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    assert list(py) == list(rows[0])
    assert all(len(col) == len(rows) for col in py.values())
    for name, col in py.items():
        cli = [r[name] for r in rows]
        if name in ("policy", "status", "clock"):
            assert list(col) == cli, name
        else:
            want = np.array([float(v) if v else np.nan for v in cli])
            assert np.array_equal(np.asarray(col, dtype=float), want, equal_nan=True), name


def test_trial_equals_the_cli_files(hpa_bin, tmp_path):
    run_cli(hpa_bin, *trial_argv(tmp_path / "t", **TRIAL, sample_clock="08:00,23:00"))
    py = hpa.trial("primary", **TRIAL, sample_clock="08:00,23:00")
    for table, name in [("patients", "patients.csv"), ("doses", "doses.csv"), ("samples", "samples.csv")]:
        assert_table_equals_csv(py[table], tmp_path / "t" / name)
    # profile_counts.csv quotes a policy name with commas (a regimen) as CSV does.
    with open(tmp_path / "t" / "profile_counts.csv", newline="") as f:
        lines = list(csv.reader(f))
    assert lines[0] == list(py["profile_counts"])
    rows = lines[1:]
    counts = py["profile_counts"]
    assert [r[0] for r in rows] == counts["policy"]
    for i, name in enumerate(["clock_min", "cortisol_bin_ug_dl", "count"], start=1):
        assert np.array_equal(np.array([float(r[i]) for r in rows]), np.asarray(counts[name], dtype=float)), name
    # Provenance differs by edge: the command records its command line and the files it wrote.
    drop = lambda d: {k: v for k, v in d.items() if k not in ("command_line", "files")}
    assert drop(py["summary"]) == drop(read_json(tmp_path / "t" / "summary.json"))
    assert drop(py["manifest"]) == drop(read_json(tmp_path / "t" / "trial.json"))
    assert set(py["patients"]["status"]) == {"ok"}
    assert np.all(py["patients"]["limit_violations"] == 0)
    assert hpa.trial("primary", **TRIAL)["samples"] is None


def test_trial_shards_concatenated_equal_the_unsharded_run(hpa_bin, tmp_path):
    whole = hpa.trial("primary", **TRIAL, threads=1)
    parts = [hpa.trial("primary", **TRIAL, shard=(k, 2)) for k in (1, 2)]
    for table in ("patients", "doses"):
        for name, col in whole[table].items():
            joined = [x for p in parts for x in p[table][name]]
            assert np.array_equal(np.asarray(joined), np.asarray(col)), (table, name)
    # And each shard equals the binary's shard.
    run_cli(hpa_bin, *trial_argv(tmp_path / "s2", **TRIAL, shard="2/2"))
    assert_table_equals_csv(parts[1]["patients"], tmp_path / "s2" / "patients.csv")


def test_trial_as_frame_and_bad_input(hpa_bin, tmp_path):
    pd = pytest.importorskip("pandas")
    f = hpa.trial("primary", patients=2, seed=1, policies=["hc20"], days=1, as_frame=True)
    assert isinstance(f["patients"], pd.DataFrame) and list(f["patients"]["patient"]) == [1, 2]
    assert isinstance(f["doses"], pd.DataFrame) and set(f["doses"]["patient"]) == {1, 2}
    p = run_cli(hpa_bin, *trial_argv(tmp_path / "x", patients=2, seed=1, policies=["hc20"], days=1, shard="3/2"), check=False)
    assert p.returncode != 0 and "--shard `3/2`: expected K/N" in p.stderr
    with pytest.raises(ValueError, match="shard=3/2: expected K/N"):
        hpa.trial("primary", patients=2, seed=1, policies=["hc20"], days=1, shard=(3, 2))
    with pytest.raises(TypeError, match="out"):
        hpa.trial("primary", patients=1, seed=1, policies=["hc20"], out="x")
    # The call is recorded as the CLI records its command line.
    call = f["manifest"]["command_line"]
    assert call[:2] == ["hpa.trial", "'primary'"] and "patients=2" in call and "days=1" in call, call
    assert call == f["summary"]["command_line"]
    # A lone policy name is a list of one, not of its letters.
    lone = hpa.trial("primary", patients=2, seed=1, policies="hc20", days=1)
    assert list(lone["patients"]["policy"]) == ["hc20", "hc20"]
    assert np.array_equal(lone["patients"]["rmse_ug_dl"], f["patients"]["rmse_ug_dl"].to_numpy())


def hc20_policy(state):
    """hc20 (12/4/4 mg at 08:00/14:00/20:00) as a Python policy."""
    return {"08:00": 12.0, "14:00": 4.0, "20:00": 4.0}.get(state["clock"], 0.0)


def test_a_python_policy_is_stepped_by_the_same_plant():
    seen = []

    def recorder(state):
        seen.append(state)
        return hc20_policy(state)

    kw = dict(patients=3, seed=5, days=2, information="oracle", measure="hourly")
    t = hpa.trial("primary", policies=["hc20", recorder], **kw)
    p = t["patients"]
    assert p["policy"] == ["hc20", "python:recorder"] * 3
    fixed, ours = (np.array(p["policy"]) == "hc20"), (np.array(p["policy"]) == "python:recorder")
    for name in ("rmse_ug_dl", "min_cortisol_ug_dl", "max_cortisol_ug_dl", "mean_daily_mg"):
        assert np.allclose(p[name][ours], p[name][fixed], rtol=1e-6, atol=1e-9), name
    d = t["doses"]
    rows = lambda pol: [(a, b, c, x) for a, pp, b, c, x in zip(d["patient"], d["policy"], d["day"], d["clock"], d["dose_mg"]) if pp == pol]
    assert rows("python:recorder") == rows("hc20")
    # Asked every hour of each patient's two days, in time order, told its measurements
    # (hourly: one a step, this step's last) and the doses it gave.
    assert len(seen) == 3 * 48
    for s in seen:
        assert s["t_min"] == 60.0 * s["step"] and s["day"] == 1 + s["step"] // 24
        assert s["clock_min"] == s["t_min"] - 1440.0 * (s["day"] - 1)
        assert len(s["measured_ug_dl"]) == s["step"] + 1 and s["measured_t_min"][-1] == s["t_min"]
        assert len(s["doses_mg"]) == s["step"] and s["doses_t_min"] == [60.0 * k for k in range(s["step"])]
    assert sorted({s["patient"] for s in seen}) == [1, 2, 3]


def test_a_python_policy_reading_cortisol_is_deterministic_and_can_be_the_baseline():
    def feedback(state):
        # 10 mg at 08:00, then 5 mg at 14:00 if the last reading was below 8 µg/dL.
        if state["clock"] == "08:00":
            return 10.0
        if state["clock"] == "14:00" and state["measured_ug_dl"] and state["measured_ug_dl"][-1] < 8.0:
            return 5.0
        return 0.0

    kw = dict(patients=6, seed=2, days=3, information="oracle", measure="hourly")
    one = hpa.trial("primary", policies=[feedback, "hc20"], threads=1, **kw)
    two = hpa.trial("primary", policies=[feedback, "hc20"], threads=2, **kw)
    for table in ("patients", "doses"):
        for name, col in one[table].items():
            assert np.array_equal(np.asarray(col), np.asarray(two[table][name])), (table, name)
    assert one["summary"]["baseline"] == "python:feedback"
    assert set(one["patients"]["status"]) == {"ok"}
    # Measuring nothing, the 14:00 dose is never given.
    blind = hpa.trial("primary", policies=[feedback], **{**kw, "measure": "none"})
    assert set(blind["doses"]["clock"]) == {"08:00"}
    assert "14:00" in set(one["doses"]["clock"])


def test_a_python_policy_s_exception_and_bad_doses_are_errors_naming_it_and_the_step():
    def boom(state):
        if state["day"] == 2 and state["clock"] == "08:00":
            return 1 / 0
        return 0.0

    kw = dict(patients=2, seed=1, days=2, information="oracle")
    with pytest.raises(RuntimeError, match=r"policy `python:boom` raised at patient \d, step 32 \(day 2, 08:00\): ZeroDivisionError") as e:
        hpa.trial("primary", policies=["hc20", boom], **kw)
    assert isinstance(e.value.__cause__, ZeroDivisionError)
    for bad, err, needle in [
        (-1.0, ValueError, r"dose -1 mg; expected a number of mg in \[0, 500\]"),
        (float("nan"), ValueError, "dose NaN mg"),
        (float("inf"), ValueError, "dose inf mg"),
        ("ten", TypeError, "returned 'ten'"),
    ]:
        def dosing(state, bad=bad):
            return bad if state["step"] == 8 else 0.0

        with pytest.raises(err, match=r"policy `python:dosing` .*patient \d, step 8 \(day 1, 08:00\)") as e:
            hpa.trial("primary", policies=[dosing], **kw)
        assert re.search(needle, str(e.value)), str(e.value)
    with pytest.raises(TypeError, match=r"policies\[1\]: expected a policy name"):
        hpa.trial("primary", policies=["hc20", 3], **kw)
    with pytest.raises(ValueError, match="given twice"):
        hpa.trial("primary", policies=[hc20_policy, hc20_policy], **kw)
