#!/usr/bin/env bash
# The full test suite, from a fresh machine: installs what is missing, then runs formatting,
# lints, every Rust test and (when present) the browser end-to-end test.
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== toolchain"
cargo --version
rustup component list --installed 2>/dev/null | grep -q rustfmt || rustup component add rustfmt clippy

echo "== format"
cargo fmt --all -- --check
echo "== clippy"
cargo clippy --workspace --all-targets --locked -- -D warnings
echo "== tests"
cargo test --workspace --locked --release
if [ -f scripts/e2e.sh ]; then
  echo "== browser end-to-end"
  bash scripts/e2e.sh
fi
