#!/usr/bin/env bash
# The Python package's tests, from a fresh machine with Python 3.9+ and the Rust toolchain: a
# virtual environment under target/, the pinned build and test tools, the package built from
# crates/hpa-py with maturin, then pytest over crates/hpa-py/tests (which run examples/python and
# compare with target/release/hpa).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
PY=${PYTHON:-python3}
VENV=target/python-venv
# crates/hpa-py is outside the workspace; sharing the workspace's target/ reuses what its build
# has in common with the workspace's. Its Cargo.lock holds the workspace's versions plus PyO3's;
# it is not `--locked`, so that a dependency added to hpa or hpa-core is added to it, not an error.
export CARGO_TARGET_DIR=$ROOT/target

echo "== python: format and lints of crates/hpa-py"
cargo fmt --manifest-path crates/hpa-py/Cargo.toml -- --check
PYO3_PYTHON=$(command -v "$PY") cargo clippy --manifest-path crates/hpa-py/Cargo.toml -- -D warnings

echo "== python: virtual environment ($VENV)"
[ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r crates/hpa-py/requirements-test.txt

echo "== python: build"
cargo build --release --locked -p hpa
rm -rf target/wheels
"$VENV/bin/maturin" build --release --quiet -m crates/hpa-py/Cargo.toml -i "$VENV/bin/python"
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps target/wheels/hpa-*.whl

echo "== python: tests"
cd crates/hpa-py/tests
HPA_BIN=$ROOT/target/release/hpa "$ROOT/$VENV/bin/python" -m pytest -q -p no:cacheprovider .
