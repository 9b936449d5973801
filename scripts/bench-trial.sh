#!/usr/bin/env bash
# Benchmark of `hpa trial`: N patients of primary-hc × {hc20, recommended}, 6 days, all cores;
# the MPC arm as the oracle (the benchmark of the simulation and the controller, without the
# day-curve fits of the default `--information fitted`); wall time, CPU time and peak memory
# (GNU time). Default N: 1000 and 10000.
#
#   bash scripts/bench-trial.sh [N …]
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p hpa --locked
[ -x /usr/bin/time ] || { apt-get update -qq && apt-get install -y -qq time >/dev/null; }
sizes=("$@")
[ ${#sizes[@]} -gt 0 ] || sizes=(1000 10000)
work="$(mktemp -d /tmp/hpa-bench-trial.XXXXXX)"
trap 'rm -rf "$work"' EXIT
printf '%8s %10s %10s %12s %14s\n' patients wall_s cpu_s peak_rss_MB patients_per_s
for n in "${sizes[@]}"; do
  /usr/bin/time -v -o "$work/time-$n" target/release/hpa trial --population primary-hc \
    --patients "$n" --seed 1 --policy hc20 --policy recommended --days 6 \
    --information oracle \
    --out "$work/run-$n" 2>"$work/log-$n"
  wall=$(awk -F': ' '/Elapsed \(wall clock\)/ {print $2}' "$work/time-$n" |
    awk -F: '{ if (NF == 3) print $1*3600 + $2*60 + $3; else print $1*60 + $2 }')
  user=$(awk -F': ' '/User time/ {print $2}' "$work/time-$n")
  sys=$(awk -F': ' '/System time/ {print $2}' "$work/time-$n")
  rss=$(awk -F': ' '/Maximum resident set size/ {print $2}' "$work/time-$n")
  awk -v n="$n" -v w="$wall" -v u="$user" -v s="$sys" -v r="$rss" \
    'BEGIN { printf "%8d %10.1f %10.1f %12.1f %14.0f\n", n, w, u + s, r / 1024, n / w }'
done
echo "load average while running: $(cut -d' ' -f1-3 /proc/loadavg)"
