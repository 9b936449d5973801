#!/usr/bin/env bash
# Regenerate the key figures of docs/reproduce.md from `hpa reproduce` (PNG, as committed).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked -p hpa
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
./target/release/hpa reproduce --quiet --out "$tmp/results"
mkdir -p docs/figures
for f in fig1_circadian fig2a_schedule_hc20 fig2b_schedule_hc25 fig3_secondary_open_loop \
  fig4_primary_open_loop fig5_primary_refsin_paper_hormones fig5_primary_refsin_recommended_hormones \
  fig5_secondary_ref15_paper_doses fig5_secondary_ref15_paper_hormones fig6_summary; do
  cp "$tmp/results/$f.png" docs/figures/
done
echo "docs/figures updated"
