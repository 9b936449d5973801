#!/usr/bin/env bash
# Run `hpa trial` on a Slurm cluster: N shards as one array job, then a merge job that starts
# when every shard has succeeded (afterok dependency).
#
#   scripts/slurm-trial.sh --shards N --out DIR [--hpa PATH] [--wait] [--sbatch-args "…"] \
#       -- TRIAL-ARGS…
#
# TRIAL-ARGS are those of `hpa trial` except --shard and --out (e.g. --population primary-hc
# --patients 100000 --seed 1 --policy hc20 --policy recommended). Shard K writes DIR/shards/K,
# the merge writes DIR/merged (identical to an unsharded run), Slurm logs go to DIR/logs.
# DIR must be on a file system every node sees. Prints the two job ids; with --wait it blocks
# until the merge has finished and fails if it did.
set -euo pipefail

shards="" out="" hpa="" wait=0 extra=""
while [ $# -gt 0 ]; do
  case "$1" in
    --shards) shards="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --hpa) hpa="$2"; shift 2 ;;
    --wait) wait=1; shift ;;
    --sbatch-args) extra="$2"; shift 2 ;;
    --) shift; break ;;
    *) echo "slurm-trial.sh: unknown option $1 (trial arguments go after --)" >&2; exit 2 ;;
  esac
done
if ! [[ "$shards" =~ ^[1-9][0-9]*$ ]]; then
  echo "slurm-trial.sh: --shards N: expected a whole number ≥ 1, got '$shards'" >&2; exit 2
fi
if [ -z "$out" ]; then echo "slurm-trial.sh: --out DIR is required" >&2; exit 2; fi
if [ -e "$out" ]; then echo "slurm-trial.sh: --out $out exists; give a new folder" >&2; exit 2; fi
for a in "$@"; do
  case "$a" in
    --shard|--shard=*|--out|--out=*) echo "slurm-trial.sh: $a is set by the script" >&2; exit 2 ;;
  esac
done
if [ -z "$hpa" ]; then
  hpa="$(cd "$(dirname "$0")/.." && pwd)/target/release/hpa"
fi
if [ ! -x "$hpa" ]; then echo "slurm-trial.sh: no hpa binary at $hpa (cargo build --release -p hpa)" >&2; exit 2; fi
hpa="$(cd "$(dirname "$hpa")" && pwd)/$(basename "$hpa")"

mkdir -p "$out/shards" "$out/logs"
out="$(cd "$out" && pwd)"
# The trial arguments, quoted for the job scripts.
args="$(printf '%q ' "$@")"

# shellcheck disable=SC2086
array_id=$(sbatch --parsable $extra --job-name=hpa-trial --array="1-$shards" \
  --output="$out/logs/shard-%a.out" --wrap \
  "exec $(printf '%q' "$hpa") trial $args --shard \${SLURM_ARRAY_TASK_ID}/$shards --out $(printf '%q' "$out/shards")/\${SLURM_ARRAY_TASK_ID}")
array_id="${array_id%%;*}"
dirs=""
for k in $(seq 1 "$shards"); do dirs="$dirs $(printf '%q' "$out/shards/$k")"; done
wait_flag=""
[ "$wait" = 1 ] && wait_flag="--wait"
# shellcheck disable=SC2086
merge_id=$(sbatch --parsable $extra $wait_flag --job-name=hpa-trial-merge \
  --dependency="afterok:$array_id" --kill-on-invalid-dep=yes \
  --output="$out/logs/merge.out" --wrap \
  "exec $(printf '%q' "$hpa") trial merge $dirs --out $(printf '%q' "$out/merged")")
merge_id="${merge_id%%;*}"
echo "shards: job $array_id (array 1-$shards); merge: job $merge_id; results in $out/merged"
