"""Every script in examples/python runs and says what it should."""

import os
import subprocess
import sys

from conftest import ROOT

EXAMPLES = ROOT / "examples" / "python"


def run_example(name, *args, cwd):
    env = dict(os.environ, MPLBACKEND="Agg")
    p = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *map(str, args)], capture_output=True, text=True, cwd=cwd, env=env
    )
    assert p.returncode == 0, p.stderr
    return p.stdout


def test_simulate_and_plot(tmp_path):
    out = run_example("simulate_plot.py", tmp_path / "c.png", cwd=tmp_path)
    assert (tmp_path / "c.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "hc20: day-6 cortisol" in out


def test_own_plant(tmp_path):
    out = run_example("own_plant.py", cwd=tmp_path)
    assert "day 4:" in out and "last day: mean cortisol" in out


def test_overhead_timing(tmp_path):
    out = run_example("overhead.py", cwd=tmp_path)
    assert "simulate 6 d hc20: CPU" in out and "mpc 6 d recommended: CPU" in out


def test_fit_day_curve(tmp_path):
    out = run_example("fit_day_curve.py", cwd=tmp_path)
    assert "w3 = " in out and "kappa = " in out and "plan for 5 ug/dL" in out


def test_trial_shards(tmp_path):
    out = run_example("trial_shards.py", 6, 3, cwd=tmp_path)
    assert "3 shards, 12 rows; equal to the unsharded run: True" in out
    assert "recommended: median RMSE" in out


def test_every_example_is_run_here():
    tested = {"simulate_plot.py", "own_plant.py", "overhead.py", "fit_day_curve.py", "trial_shards.py"}
    assert {p.name for p in EXAMPLES.glob("*.py")} == tested
