#!/usr/bin/env bash
# Bring up a single-node Slurm cluster on this machine (Debian packages, no systemd) so the
# `itzdem sweep --slurm` integration tests can submit real job arrays. Run as root.
# Idempotent: a second call restarts the daemons with the same configuration.
# Stop with .ci/slurm-down.sh.
set -euo pipefail

CPUS="${SLURM_CPUS:-2}"
export DEBIAN_FRONTEND=noninteractive

if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null \
    || ! command -v sbatch >/dev/null || ! command -v munged >/dev/null; then
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends slurmctld slurmd slurm-client munge >/dev/null
fi

# Start from a clean slate: stale daemons or state from an earlier bring-up confuse slurmctld.
"$(dirname "$0")/slurm-down.sh" >/dev/null 2>&1 || true

# munge: authentication between the Slurm daemons and clients.
mkdir -p /etc/munge /var/lib/munge /var/log/munge /run/munge
if [ ! -s /etc/munge/munge.key ]; then
  dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key status=none
fi
chown -R munge:munge /etc/munge /var/lib/munge /var/log/munge /run/munge
chmod 0700 /etc/munge
chmod 0400 /etc/munge/munge.key
chmod 0755 /run/munge
runuser -u munge -- /usr/sbin/munged
for _ in $(seq 1 50); do
  munge -n >/dev/null 2>&1 && break
  sleep 0.1
done
munge -n | unmunge >/dev/null

HOST="$(hostname -s)"
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
cat > /etc/slurm/slurm.conf <<CONF
# Written by .ci/slurm-up.sh: one node, ${CPUS} CPUs, no accounting, no cgroups.
ClusterName=itzdem-ci
SlurmctldHost=${HOST}(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
# srun starts the ranks of an MPI run (`[slurm] ntasks`) through PMI-2, which MPICH speaks.
MpiDefault=pmi2
ReturnToService=2
SchedulerType=sched/backfill
MaxArraySize=10001
NodeName=${HOST} NodeAddr=127.0.0.1 CPUs=${CPUS} State=UNKNOWN
PartitionName=debug Nodes=${HOST} Default=YES MaxTime=INFINITE State=UP
CONF
/usr/sbin/slurmctld
/usr/sbin/slurmd

# Wait until the node is idle (up to 60 s).
for _ in $(seq 1 120); do
  state="$(sinfo -h -N -o '%T' 2>/dev/null | head -n1 || true)"
  if [ "$state" = "idle" ]; then
    sinfo
    exit 0
  fi
  sleep 0.5
done
echo "slurm-up: node never became idle; state: '${state:-}'" >&2
sinfo -N -l >&2 || true
tail -n 30 /var/log/slurm/slurmctld.log /var/log/slurm/slurmd.log >&2 || true
exit 1
