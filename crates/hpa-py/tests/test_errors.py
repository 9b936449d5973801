"""Bad input raises an exception with the command's message."""

import pickle

import pytest

import hpa
from conftest import run_cli


def cli_message(hpa_bin, *args):
    p = run_cli(hpa_bin, *args, check=False)
    assert p.returncode != 0
    return p.stderr.strip().removeprefix("hpa: error: ")


def test_messages_are_the_clis(hpa_bin, tmp_path):
    cases = [
        (lambda: hpa.simulate(hpa.Patient("primary"), days=0), ["simulate", "--patient", "primary", "--days", "0"]),
        (
            lambda: hpa.simulate(hpa.Patient("primary"), regimen="08:00=x"),
            ["simulate", "--patient", "primary", "--regimen", "08:00=x"],
        ),
        (
            lambda: hpa.mpc(hpa.Patient("primary"), 10, horizon=0),
            ["mpc", "--patient", "primary", "--reference", "10", "--horizon", "0", "--out", tmp_path / "o"],
        ),
        (
            lambda: hpa.mpc(hpa.Patient("primary"), 10, dose_times="08:30"),
            ["mpc", "--patient", "primary", "--reference", "10", "--dose-times", "08:30", "--out", tmp_path / "o"],
        ),
        (
            lambda: hpa.mpc(hpa.Patient("primary"), 500),
            ["mpc", "--patient", "primary", "--reference", "500", "--out", tmp_path / "o"],
        ),
    ]
    for call, argv in cases:
        with pytest.raises(ValueError) as e:
            call()
        assert str(e.value) == cli_message(hpa_bin, *argv)
    assert not (tmp_path / "o").exists()


def test_bad_patient_and_parameters(hpa_bin, tmp_path):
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
    with pytest.raises(ValueError) as e:
        hpa.Patient("primary", params=bad)
    assert str(e.value) == cli_message(hpa_bin, "equilibrium", "--patient", "primary", "--params", bad, "--json")
    with pytest.raises(OSError, match="cannot read parameter file"):
        hpa.Patient("primary", params=tmp_path / "missing.toml")


def test_flags_that_do_not_belong_here():
    p = hpa.Patient("primary")
    with pytest.raises(ValueError, match="unexpected argument '--horizont'"):
        hpa.mpc(p, 10, horizont=3)
    with pytest.raises(ValueError, match="results are returned"):
        hpa.simulate(p, out="x.csv")
    with pytest.raises(ValueError, match="not a controller setting"):
        hpa.Controller(p, 10, days=3)
    with pytest.raises(TypeError):
        hpa.simulate(p, days=True)


def test_a_patient_pickles_with_its_parameters():
    p = hpa.Patient("secondary-hc", k2=0.001, delta=70.0)
    q = pickle.loads(pickle.dumps(p))
    assert q.preset == "secondary-hc" and q.params == p.params
    table = {r["name"]: r for r in p.parameter_table()}
    assert table["delta"]["unit"] == "min" and table["k2"]["value"] == 0.001
