"""Formulation policies in hpa.trial: the strings of `hpa trial --policy` (clinical:efmody,
plenadren:SPEC, pump:FILE), the same tables as the binary's files, and bad ones refused naming
the policy."""

import numpy as np
import pytest

import hpa
from conftest import read_json, run_cli

POLICIES = ["clinical:efmody", "plenadren:07:00=20"]
TRIAL = dict(patients=3, seed=5, days=2, information="oracle")


def test_a_tiny_trial_of_formulations_equals_the_binary(hpa_bin, tmp_path):
    py = hpa.trial("primary-hc", policies=POLICIES, **TRIAL)
    p = py["patients"]
    assert list(p["policy"]) == POLICIES * 3
    assert list(p["status"]) == ["ok"] * 6
    daily = np.asarray(p["mean_daily_mg"])
    # Plenadren 20 mg once a day; Efmody's plan within the guideline's 15–25 mg/day.
    assert np.all(daily[1::2] == 20.0)
    assert np.all((daily[0::2] >= 15.0) & (daily[0::2] <= 25.0))
    # Efmody's bedtime dose covers 07:00.
    assert np.all(np.asarray(p["below_3_at_0700"])[0::2] == 0.0)
    args = ["trial", "--population", "primary-hc", "--patients", "3", "--seed", "5", "--days", "2"]
    args += ["--information", "oracle", "--out", tmp_path / "t"]
    for x in POLICIES:
        args += ["--policy", x]
    run_cli(hpa_bin, *args)
    summary = read_json(tmp_path / "t" / "summary.json")
    for name in POLICIES:
        for metric in ("mean_daily_mg", "below_3_at_0700", "cortisol_0700_ug_dl"):
            assert py["summary"]["policies"][name][metric] == summary["policies"][name][metric]


def test_a_pump_file_is_hashed_and_bad_formulation_policies_are_refused(tmp_path):
    program = tmp_path / "program.csv"
    program.write_text("start,end,mg_per_h\n00:00,08:00,1.2\n08:00,24:00,0.5\n")
    py = hpa.trial("primary-hc", policies=[f"pump:{program}"], **TRIAL)
    files = py["manifest"]["policy_files"]
    assert files[0]["policy"] == f"pump:{program}" and len(files[0]["sha256"]) == 64
    assert np.allclose(py["patients"]["mean_daily_mg"], 1.2 * 8 + 0.5 * 16)
    for policy, message in [
        ("plenadren:07:00=10,19:00=10", "once a day, on waking"),
        ("efmody:07:00=7", "not made of whole 5, 10, 20 mg units"),
        (f"pump:{tmp_path / 'none.csv'}", "none.csv"),
    ]:
        with pytest.raises(ValueError, match=message):
            hpa.trial("primary-hc", policies=[policy], **TRIAL)
    with pytest.raises(ValueError, match="releases into the depot of the oral dose model"):
        hpa.trial("primary-hc", policies=["clinical:efmody"], dose_model="bolus", **TRIAL)


def test_a_pump_loop_policy_runs_within_its_limits_and_is_refused_by_name():
    py = hpa.trial("primary-hc", policies=["pump:standard", "pump-loop:standard"], **TRIAL)
    p = py["patients"]
    assert list(p["status"]) == ["ok"] * 6
    assert np.all(np.asarray(p["limit_violations"]) == 0)
    waking = np.asarray(p["waking_time_below_3"])
    assert waking[1::2].mean() <= waking[0::2].mean()
    with pytest.raises(ValueError, match="`pump-loop:`: expected pump-loop:standard"):
        hpa.trial("primary-hc", policies=["pump-loop:"], **TRIAL)
