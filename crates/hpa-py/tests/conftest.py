"""Shared helpers: the `hpa` binary of this repository and CSV/JSON readers for its output."""

import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]


@pytest.fixture(scope="session")
def hpa_bin():
    """The release binary built from the same sources as the package."""
    path = pathlib.Path(os.environ.get("HPA_BIN", ROOT / "target" / "release" / "hpa"))
    assert path.is_file(), f"{path} missing: cargo build --release -p hpa"
    return path


def run_cli(hpa_bin, *args, check=True):
    """Run `hpa ARGS`; the completed process."""
    p = subprocess.run([str(hpa_bin), *map(str, args)], capture_output=True, text=True)
    if check:
        assert p.returncode == 0, p.stderr
    return p


def read_csv(path_or_text):
    """A CSV with a header as {column: numpy array} (text columns stay text)."""
    text = pathlib.Path(path_or_text).read_text() if isinstance(path_or_text, pathlib.Path) else path_or_text
    lines = text.strip().splitlines()
    names = lines[0].split(",")
    rows = [line.split(",") for line in lines[1:]]
    out = {}
    for i, n in enumerate(names):
        col = [r[i] for r in rows]
        try:
            out[n] = np.array([float(v) for v in col])
        except ValueError:
            out[n] = col
    return out


def read_json(path):
    return json.loads(pathlib.Path(path).read_text())
