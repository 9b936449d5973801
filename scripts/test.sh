#!/usr/bin/env bash
# The full test suite, from a fresh machine: installs what is missing, then runs formatting,
# lints, every Rust test, the Python package's tests and (when present) the browser end-to-end
# test.
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== toolchain"
cargo --version
# Each component on its own (a toolchain may have rustfmt but not clippy); without rustup the
# toolchain's own packaging must provide them.
if command -v rustup >/dev/null 2>&1; then
  for c in rustfmt clippy; do
    installed="$(rustup component list --installed 2>/dev/null || true)"
    grep -q "^$c" <<<"$installed" || rustup component add "$c"
  done
fi

echo "== format"
cargo fmt --all -- --check
echo "== clippy"
cargo clippy --workspace --all-targets --locked -- -D warnings
echo "== tests"
cargo test --workspace --locked --release
echo "== Slurm: a sharded trial on a one-node cluster, merged == unsharded"
if [ "$(id -u)" = 0 ]; then
  # Installs Debian's slurm-wlm and munge when missing; about 15 s once installed.
  bash scripts/slurm-demo.sh
else
  echo "skipped: starting Slurm's daemons needs root"
fi
echo "== python package"
bash scripts/python-test.sh
if [ -f scripts/e2e.sh ]; then
  echo "== browser end-to-end"
  bash scripts/e2e.sh
fi
