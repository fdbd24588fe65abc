#!/usr/bin/env bash
# Stop the daemons .ci/slurm-up.sh started (by their pid files) and forget queued jobs.
set -uo pipefail

stop() {
  local pidfile="$1"
  [ -s "$pidfile" ] || return 0
  local pid
  pid="$(cat "$pidfile")"
  if kill -0 "$pid" 2>/dev/null; then
    kill "$pid"
    for _ in $(seq 1 50); do
      kill -0 "$pid" 2>/dev/null || break
      sleep 0.1
    done
  fi
  rm -f "$pidfile"
}

stop /run/slurmd.pid
stop /run/slurmctld.pid
stop /run/munge/munged.pid
rm -rf /var/spool/slurmctld/* /var/spool/slurmd/*
exit 0
