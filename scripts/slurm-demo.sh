#!/usr/bin/env bash
# A real Slurm run of an in-silico trial on this machine: installs Debian's slurm-wlm and munge
# when missing, starts munged, slurmctld and slurmd for localhost (a one-node cluster), submits
# a sharded trial with scripts/slurm-trial.sh, and checks that the merged result equals the
# unsharded run byte for byte. Stops the daemons it started. Needs root (apt-get, daemons).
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
start=$(date +%s%N)
echo "== sbatch: 4 shards and a merge job"
bash scripts/slurm-trial.sh --shards 4 --out "$work/slurm" --wait -- "${trial[@]}"
end=$(date +%s%N)
squeue || true
echo "== unsharded run"
target/release/hpa trial "${trial[@]}" --out "$work/single"
echo "== comparing merged and unsharded files"
n=0
for f in "$work/single"/*; do
  cmp "$f" "$work/slurm/merged/$(basename "$f")"
  n=$((n + 1))
done
[ "$(ls "$work/slurm/merged" | wc -l)" = "$n" ]
ms=$(( (end - start) / 1000000 ))
printf 'slurm-demo: OK: %d files identical; the Slurm run took %d.%03d s\n' "$n" $((ms / 1000)) $((ms % 1000))
