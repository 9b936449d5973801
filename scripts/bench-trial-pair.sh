#!/usr/bin/env bash
# The trial benchmark of scripts/bench-trial.sh, this build against the build of another commit,
# run in turn (A B A B …) so that both see the same host speed: N patients of primary-hc ×
# {hc20, recommended}, 6 days, the MPC arm as the oracle, all cores. Prints each run and the
# medians of wall and CPU time (GNU time) and of the pairwise wall ratios A/B. The other commit
# is built in a temporary git worktree (removed at the end); its target folder is kept under
# target/bench-base so that a second call builds nothing.
#
#   bash scripts/bench-trial-pair.sh COMMIT [N=10000] [RUNS=3]
set -euo pipefail
cd "$(dirname "$0")/.."
base_commit="${1:?usage: bench-trial-pair.sh COMMIT [N] [RUNS]}"
n="${2:-10000}"
runs="${3:-3}"
git rev-parse --verify --quiet "$base_commit^{commit}" >/dev/null ||
  { echo "bench-trial-pair.sh: COMMIT: '$base_commit' is not a commit of this repository" >&2; exit 2; }
[[ "$n" =~ ^[1-9][0-9]*$ && "$runs" =~ ^[1-9][0-9]*$ ]] ||
  { echo "bench-trial-pair.sh: N and RUNS: expected positive whole numbers" >&2; exit 2; }
[ -x /usr/bin/time ] || { apt-get update -qq && apt-get install -y -qq time >/dev/null; }
cargo build --release -p hpa --locked
work="$(mktemp -d /tmp/hpa-bench-pair.XXXXXX)"
tree="$work/base"
cleanup() { git worktree remove --force "$tree" 2>/dev/null || true; rm -rf "$work"; }
trap cleanup EXIT
git worktree add --detach --quiet "$tree" "$base_commit"
mkdir -p target/bench-base
CARGO_TARGET_DIR="$PWD/target/bench-base" cargo build --release -p hpa --locked \
  --manifest-path "$tree/Cargo.toml"
cp target/release/hpa "$work/hpa-a"
cp target/bench-base/release/hpa "$work/hpa-b"
one() { # one run of binary $1 (a or b): prints "wall_s cpu_s"
  rm -rf "$work/out"
  /usr/bin/time -f '%e %U %S' -o "$work/time" "$work/hpa-$1" trial --population primary-hc \
    --patients "$n" --seed 1 --policy hc20 --policy recommended --days 6 \
    --information oracle --out "$work/out" 2>"$work/log" >/dev/null
  awk '{ printf "%.2f %.2f\n", $1, $2 + $3 }' "$work/time"
}
median() { sort -g | awk '{ v[NR] = $1 } END { print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2 }'; }
: >"$work/a"; : >"$work/b"; : >"$work/ratio"
printf '%4s %12s %12s %12s %12s\n' run A_wall_s A_cpu_s B_wall_s B_cpu_s
for i in $(seq "$runs"); do
  read -r aw ac < <(one a)
  read -r bw bc < <(one b)
  echo "$aw $ac" >>"$work/a"; echo "$bw $bc" >>"$work/b"
  awk -v a="$aw" -v b="$bw" 'BEGIN { printf "%.4f\n", a / b }' >>"$work/ratio"
  printf '%4d %12s %12s %12s %12s\n' "$i" "$aw" "$ac" "$bw" "$bc"
done
echo "A = this build ($(git rev-parse --short HEAD)), B = $base_commit, $n patients, $runs runs each"
echo "median wall: A $(cut -d' ' -f1 "$work/a" | median) s, B $(cut -d' ' -f1 "$work/b" | median) s"
echo "median CPU:  A $(cut -d' ' -f2 "$work/a" | median) s, B $(cut -d' ' -f2 "$work/b" | median) s"
echo "median of the pairwise wall ratios A/B: $(median <"$work/ratio")"
echo "load average after the runs: $(cut -d' ' -f1-3 /proc/loadavg)"
