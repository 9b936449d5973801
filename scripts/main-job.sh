#!/usr/bin/env bash
# The main job on embedded defaults: every experiment and figure of the seed paper (`hpa
# reproduce`) — circadian drive, standard schedules, open-loop comparisons for secondary and
# primary AI, the 12 MPC cases and the summary — as CSV, SVG, PNG and results/report.md.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked -p hpa
# results/ is this script's output folder; an earlier report there is replaced as a whole.
if [ -d results ] && [ ! -f results/report.md ]; then
  rm -rf results
fi
./target/release/hpa reproduce --out results
echo "open results/report.md"
