#!/usr/bin/env bash
# A real Slurm run of an in-silico trial on this machine: installs Debian's slurm-wlm and munge
# when missing, starts munged, slurmctld and slurmd for localhost (a one-node cluster), and with
# scripts/slurm-trial.sh: a submission that sbatch refuses (nothing left behind, the retry
# works), a sharded trial (array throttled to 2) in which shard 3 fails once, the resubmission of
# that shard alone and the merge it triggers, and a merge run alone (--only-merge); each merged
# result must equal the unsharded run byte for byte, and each shard's log must be kept. Stops the
# daemons it started. Needs root (apt-get, daemons).
#
#   bash scripts/slurm-demo.sh [--keep DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
root="$(pwd)"
keep=""
[ "${1:-}" = "--keep" ] && keep="${2:?--keep DIR}"

if ! command -v slurmctld >/dev/null 2>&1 || ! command -v munged >/dev/null 2>&1; then
  echo "== installing slurm-wlm and munge (Debian packages)"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends slurm-wlm munge >/dev/null
fi
[ -x target/release/hpa ] || cargo build --release -p hpa --locked

work="$(mktemp -d /tmp/hpa-slurm-demo.XXXXXX)"
conf="$work/etc"
mkdir -p "$conf" "$work/spool/ctld" "$work/spool/d" "$work/munge" "$work/run"
host="$(hostname -s)"
cpus="$(nproc)"
cat > "$conf/slurm.conf" <<CONF
ClusterName=hpa-demo
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$work/munge/munge.socket.2
StateSaveLocation=$work/spool/ctld
SlurmdSpoolDir=$work/spool/d
SlurmctldPidFile=$work/run/slurmctld.pid
SlurmdPidFile=$work/run/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
SlurmctldPort=16817
SlurmdPort=16818
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SwitchType=switch/none
MpiDefault=none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
SchedulerType=sched/backfill
NodeName=$host CPUs=$cpus State=UNKNOWN
PartitionName=demo Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
: > "$conf/cgroup.conf"
export SLURM_CONF="$conf/slurm.conf"

pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  sleep 1
  if [ -n "$keep" ]; then mkdir -p "$keep" && cp -r "$work"/. "$keep"/; fi
  rm -rf "$work"
}
trap cleanup EXIT

echo "== starting munged, slurmctld, slurmd ($host, $cpus CPUs)"
key="$work/munge/munge.key"
dd if=/dev/urandom of="$key" bs=1024 count=1 status=none
chmod 400 "$key"
munged --key-file="$key" --socket="$work/munge/munge.socket.2" \
  --pid-file="$work/run/munged.pid" --log-file="$work/munge.log" --seed-file="$work/munge/seed" \
  --force
for _ in $(seq 50); do [ -s "$work/run/munged.pid" ] && break; sleep 0.1; done
pids+=("$(cat "$work/run/munged.pid")")
slurmctld -D -i -f "$SLURM_CONF" >"$work/slurmctld.out" 2>&1 &
pids+=("$!")
slurmd -D -f "$SLURM_CONF" >"$work/slurmd.out" 2>&1 &
pids+=("$!")
for _ in $(seq 100); do
  sinfo -h -o %T 2>/dev/null | grep -qE '^(idle|mixed|allocated)' && break
  sleep 0.2
done
sinfo

trial=(--population primary-hc --patients 60 --seed 7 --policy hc20 --policy recommended
       --days 3 --sample-clock 08:00,16:00)
echo "== unsharded run"
target/release/hpa trial "${trial[@]}" --out "$work/single"
same_as_single() {
  local n=0 f
  for f in "$work/single"/*; do
    cmp "$f" "$1/$(basename "$f")"
    n=$((n + 1))
  done
  [ "$(ls "$1" | wc -l)" = "$n" ]
  echo "$n files identical to the unsharded run"
}

echo "== a submission sbatch refuses leaves nothing behind"
if bash scripts/slurm-trial.sh --shards 4 --out "$work/slurm" --sbatch-args "--partition=nosuch" \
     -- "${trial[@]}" 2>"$work/refused.err"; then
  echo "slurm-demo: FAILED: a submission to a missing partition succeeded" >&2; exit 1
fi
cat "$work/refused.err"
[ ! -e "$work/slurm" ] || { echo "slurm-demo: FAILED: the refused submission left $work/slurm" >&2; exit 1; }

echo "== sbatch: 4 shards (at most 2 at once) and a merge job; shard 3 fails once"
# The hpa binary as the jobs see it: shard 3 fails on its first run.
cat > "$work/hpa-fail-once" <<WRAP
#!/usr/bin/env bash
if [ "\${SLURM_ARRAY_TASK_ID:-}" = 3 ] && [ ! -e "$work/failed-once" ]; then
  touch "$work/failed-once"; echo "shard 3: a node failure, simulated" >&2; exit 1
fi
exec "$root/target/release/hpa" "\$@"
WRAP
chmod +x "$work/hpa-fail-once"
start=$(date +%s%N)
if bash scripts/slurm-trial.sh --shards 4 --max-running 2 --out "$work/slurm" --hpa "$work/hpa-fail-once" \
     --wait -- "${trial[@]}" >"$work/submit.out" 2>"$work/submit.err"; then
  echo "slurm-demo: FAILED: the run with a failing shard succeeded" >&2; exit 1
fi
cat "$work/submit.out" "$work/submit.err"
grep -q "failed shards: 3 " "$work/submit.err"
array_id=$(sed -n 's/^shards: job \([0-9]*\).*/\1/p' "$work/submit.out")
# Read the whole record before matching: `scontrol … | grep -q` under pipefail fails when grep
# stops reading at the first match and scontrol's next write gets SIGPIPE.
array_record="$(scontrol show job "$array_id")"
grep -q "ArrayTaskThrottle=2" <<<"$array_record" ||
  { echo "slurm-demo: FAILED: the array is not throttled to 2:" >&2; echo "$array_record" >&2; exit 1; }
[ ! -e "$work/slurm/shards/3" ] && [ ! -e "$work/slurm/merged" ]

echo "== resubmit shard 3 alone; its merge follows"
bash scripts/slurm-trial.sh --out "$work/slurm" --resubmit 3 --wait
end=$(date +%s%N)
same_as_single "$work/slurm/merged"
[ "$(ls "$work/slurm/logs"/shard-3-*.out | wc -l)" = 2 ] ||
  { echo "slurm-demo: FAILED: the failed shard's log was not kept" >&2; exit 1; }

echo "== the merge alone (--only-merge)"
rm -rf "$work/slurm/merged"
bash scripts/slurm-trial.sh --out "$work/slurm" --only-merge --wait
same_as_single "$work/slurm/merged"
squeue || true
ls "$work/slurm/logs"
ms=$(( (end - start) / 1000000 ))
printf 'slurm-demo: OK: refused submission clean, failed shard resubmitted, merges identical; the Slurm run with its resubmission took %d.%03d s\n' $((ms / 1000)) $((ms % 1000))
