#!/usr/bin/env bash
# The main job on embedded defaults: the seed's standard therapy (hc20, hc25) and the untreated
# course for both AI conditions and the healthy individual, six days, into results/.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked -p hpa
mkdir -p results
for patient in primary secondary normal; do
  for regimen in none hc20 hc25; do
    [ "$patient" = normal ] && [ "$regimen" != none ] && continue
    out="results/simulate_${patient}_${regimen}.csv"
    ./target/release/hpa simulate --patient "$patient" --regimen "$regimen" --days 6 --out "$out"
    echo "wrote $out"
  done
done
