#!/usr/bin/env bash
# The Slurm job array of `densus sweep --slurm` on a real one-node cluster on localhost
# (Debian's slurm-wlm and munge, root): starts munged, slurmctld and slurmd with a private
# configuration, submits the array, checks every point completed, submits again (every task
# must skip), then tears the cluster down. ctest label `slurm` (not in the default suite):
#   apt-get install slurm-wlm munge; ctest --test-dir build -L slurm --output-on-failure
# Exit 77 (ctest: skipped) when slurm-wlm is not installed or we are not root.
set -euo pipefail
densus=${1:?usage: local_cluster_test.sh DENSUS_BINARY}
command -v slurmctld >/dev/null && command -v slurmd >/dev/null && command -v munged >/dev/null || {
  echo "slurm-wlm/munge not installed: skipped"; exit 77; }
[ "$(id -u)" = 0 ] || { echo "needs root (slurmd): skipped"; exit 77; }

work=$(mktemp -d /tmp/densus_slurm_XXXXXX)
export SLURM_CONF=$work/slurm.conf
cleanup() {
  scancel --quiet --user=root 2>/dev/null || true
  for pidfile in "$work/slurmd.pid" "$work/slurmctld.pid"; do
    [ -f "$pidfile" ] && kill "$(cat "$pidfile")" 2>/dev/null || true
  done
  sleep 1
  rm -rf "$work"
}
trap cleanup EXIT
mkdir -p "$work"/{state,spool}
cat > "$SLURM_CONF" <<CONF
ClusterName=densustest
SlurmctldHost=localhost
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
JobCompType=jobcomp/none
MpiDefault=none
NodeName=localhost CPUs=$(nproc) State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF
if ! pgrep -x munged >/dev/null; then
  [ -f /etc/munge/munge.key ] || { dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key 2>/dev/null; chmod 400 /etc/munge/munge.key; }
  mkdir -p /run/munge
  munged --force
fi
slurmctld
slurmd
for _ in $(seq 60); do sinfo -h -o %t 2>/dev/null | grep -q idle && break; sleep 1; done
sinfo -h -o %t | grep -q idle || { echo "FAIL: the node never became idle"; cat "$work"/*.log; exit 1; }

cat > "$work/base.toml" <<SCENE
[particles]
count = 60
phi = 0.4
[integrator]
end_strain = 0.005
SCENE
printf '[sweep]\nbase = "base.toml"\nname = "s"\n[sweep.vary]\n"particles.seed" = [1, 2, 3]\n' > "$work/s.toml"
"$densus" sweep "$work/s.toml" --out "$work/out" --slurm
sbatch --wait "$work/out/s/sweep.slurm"
for k in 0 1 2; do
  dir=$(sed -n "$((k + 1))p" "$work/out/s/tasks.txt")
  grep -qs '"status": *"completed"' "$dir/summary.json" || { echo "FAIL: task $k ($dir) did not complete"; cat "$dir/run.log" "$work"/out/s/slurm-*.out || true; exit 1; }
done
# A second submission skips every completed point.
rm -f "$work"/out/s/slurm-*.out
sbatch --wait "$work/out/s/sweep.slurm"
[ "$(cat "$work"/out/s/slurm-*.out | grep -c 'already completed; skipping')" = 3 ] || {
  echo "FAIL: the second submission did not skip all three points"; cat "$work"/out/s/slurm-*.out; exit 1; }
echo "PASS: 3 array tasks ran and completed on a local Slurm cluster; a second submission skipped them"
