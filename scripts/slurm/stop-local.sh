#!/usr/bin/env bash
# Stops the cluster of start-local.sh: cancels its jobs, stops slurmd and slurmctld (by
# their pid files), leaves munged running (other software may use it). Idempotent.
set -uo pipefail
dir=${PROCBAKE_SLURM_DIR:-/tmp/procbake-slurm}
export SLURM_CONF=$dir/slurm.conf
[ -f "$SLURM_CONF" ] && timeout 5 scancel --full --user=root 2>/dev/null
for d in slurmd slurmctld; do
  pidf=$dir/$d.pid
  [ -f "$pidf" ] || continue
  pid=$(cat "$pidf")
  if kill -0 "$pid" 2>/dev/null; then
    kill "$pid"
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
  fi
  rm -f "$pidf"
done
echo "stop-local: stopped"
