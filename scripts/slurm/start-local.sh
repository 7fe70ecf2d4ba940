#!/usr/bin/env bash
# Starts a single-node Slurm cluster on this machine (docs/cluster.md): munged, slurmctld
# and slurmd as root, node "localhost" with 2 CPUs, one partition "procbake". Idempotent:
# a cluster that already answers is left alone. Needs root and the Debian packages
# slurm-wlm and munge (scripts/deps.sh test).
#   scripts/slurm/start-local.sh            # then: export SLURM_CONF=$PROCBAKE_SLURM_DIR/slurm.conf
# Environment: PROCBAKE_SLURM_DIR (state, logs, slurm.conf; default /tmp/procbake-slurm),
# PROCBAKE_SLURM_PORT (slurmctld port; slurmd uses the next one; default 6817).
# Exit status: 0 running, 77 Slurm cannot run here (message on stderr), 1 other errors.
set -euo pipefail
dir=${PROCBAKE_SLURM_DIR:-/tmp/procbake-slurm}
port=${PROCBAKE_SLURM_PORT:-6817}
conf=$dir/slurm.conf
export SLURM_CONF=$conf

skip() { echo "start-local: cannot start Slurm here: $*" >&2; exit 77; }
[ "$(id -u)" -eq 0 ] || skip "needs root (munged, slurmd as root)"
for b in munged slurmctld slurmd sbatch squeue scontrol sinfo; do
  command -v "$b" >/dev/null || skip "$b not found: install slurm-wlm munge (scripts/deps.sh test)"
done

if [ -f "$conf" ] && timeout 5 scontrol ping 2>/dev/null | grep -q UP &&
   timeout 5 sinfo -h -N -o '%T' 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then
  echo "start-local: already running (SLURM_CONF=$conf)"
  exit 0
fi

mkdir -p "$dir/ctld" "$dir/d" "$dir/log"
cpus=2
mem_mb=$(awk '/MemTotal/ {print int($2 / 1024 * 0.8)}' /proc/meminfo)

# munge: the Debian package made /etc/munge/munge.key; create one if it is missing.
if [ ! -s /etc/munge/munge.key ]; then
  if command -v mungekey >/dev/null; then mungekey --create --force; else
    dd if=/dev/urandom of=/etc/munge/munge.key bs=1 count=1024 status=none; fi
  chown munge:munge /etc/munge/munge.key 2>/dev/null || true
  chmod 400 /etc/munge/munge.key
fi
mkdir -p /run/munge /var/lib/munge /var/log/munge
chown munge:munge /run/munge /var/lib/munge /var/log/munge 2>/dev/null || true
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
  if id munge >/dev/null 2>&1 && command -v runuser >/dev/null; then
    runuser -u munge -- munged || munged --force || skip "munged does not start"
  else
    munged --force || skip "munged does not start"
  fi
  for _ in $(seq 50); do munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break; sleep 0.1; done
  munge -n | unmunge >/dev/null 2>&1 || skip "munge does not answer"
fi

cat > "$conf.tmp" <<CONF
# Written by scripts/slurm/start-local.sh: a one-node test cluster.
ClusterName=procbake
SlurmctldHost=localhost
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
SwitchType=switch/none
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
ReturnToService=2
JobRequeue=1
MinJobAge=600
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
KillWait=5
StateSaveLocation=$dir/ctld
SlurmdSpoolDir=$dir/d
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
NodeName=localhost NodeHostname=localhost CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
MaxArraySize=100001
PartitionName=procbake Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF
mv "$conf.tmp" "$conf"

alive() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }
alive "$dir/slurmctld.pid" || slurmctld -f "$conf" || skip "slurmctld does not start (see $dir/log/slurmctld.log)"
for _ in $(seq 100); do scontrol ping 2>/dev/null | grep -q UP && break; sleep 0.1; done
scontrol ping 2>/dev/null | grep -q UP || skip "slurmctld does not answer (see $dir/log/slurmctld.log)"
alive "$dir/slurmd.pid" || slurmd -f "$conf" -N localhost || skip "slurmd does not start (see $dir/log/slurmd.log)"
for _ in $(seq 150); do
  state=$(sinfo -h -N -o '%T' 2>/dev/null | head -1)
  case "$state" in idle|mixed|allocated) break ;; esac
  sleep 0.2
done
case "$state" in
  idle|mixed|allocated) ;;
  down*|drain*) scontrol update NodeName=localhost State=RESUME >/dev/null 2>&1 || true; sleep 1
                state=$(sinfo -h -N -o '%T' | head -1) ;;
esac
case "$state" in
  idle|mixed|allocated) echo "start-local: running, node localhost $state (export SLURM_CONF=$conf)" ;;
  *) skip "node localhost is \"$state\" (see $dir/log/slurmd.log)" ;;
esac
