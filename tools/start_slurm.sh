#!/usr/bin/env bash
# A single-node Slurm cluster on this host, for CI and the tests that submit
# array jobs (sbatch --array) on a Debian 12 machine without systemd:
# - installs munge and Slurm 22.05 (tools/install_packages.sh);
# - creates the munge key if absent and starts munged (as the munge user);
# - writes /etc/slurm/slurm.conf: one node (this host, `hostname -s`, reached
#   on 127.0.0.1; CPUs from nproc, RealMemory 95 % of MemTotal), partition
#   "debug" (default, no time limit), cores as the consumable resource (one
#   1-CPU task per core; --mem checked against RealMemory, not reserved), no
#   cgroups, no accounting (so no sacct). Tuned for short test jobs: pending
#   jobs start within a second (batch_sched_delay=0), finished ones are
#   forgotten after 5 s (MinJobAge=5, so sbatch --wait polls every 2 s rather
#   than backing off to 32 s), and an impossible request fails at submission
#   (EnforcePartLimits) instead of pending forever. A slurm.conf this script
#   did not write is never overwritten;
# - starts slurmctld and slurmd directly and waits (60 s at most) until the
#   node is up (idle, or running jobs), resuming it when it comes up down.
# Idempotent: what runs already is kept; a second call takes under a second.
#
#   tools/start_slurm.sh          # as root
#   tools/start_slurm.sh --stop   # stops the daemons this script started
#
# Logs: /var/log/slurm/slurmctld.log, slurmd.log, jobcomp.log (one line per
# finished job, with its exit code) and /var/log/munge/munged.log.
set -euo pipefail
cd "$(dirname "$0")/.."
conf=/etc/slurm/slurm.conf
marker="# Written by fullslam's tools/start_slurm.sh, which rewrites it; delete this line to keep edits."
started=/run/start_slurm  # one file per daemon this script started
declare -A pidfile=([munged]=/run/munge/munged.pid [slurmctld]=/run/slurmctld.pid [slurmd]=/run/slurmd.pid)

alive() {  # alive PID: a process, not a zombie
  [[ -n $1 && -d /proc/$1 ]] && ! grep -q '^State:.*zombie' "/proc/$1/status" 2>/dev/null
}
pid_of() {  # pid_of DAEMON: the pid in its pid file, if a live process of that name
  local pid
  pid=$(cat "${pidfile[$1]}" 2>/dev/null) || return 1
  [[ $(cat "/proc/$pid/comm" 2>/dev/null) == "$1" ]] && alive "$pid" && echo "$pid"
}
stop() {  # stop DAEMON...: those of them this script started
  local d pid
  for d in "$@"; do
    if [[ -f $started/$d ]] && pid=$(pid_of "$d"); then
      kill "$pid"
      for _ in $(seq 100); do alive "$pid" || break; sleep 0.1; done
      if alive "$pid"; then echo "start_slurm: $d (pid $pid) did not stop" >&2; exit 1; fi
      echo "start_slurm: stopped $d"
    fi
    rm -f "$started/$d"
  done
}

if [[ $(id -u) -ne 0 ]]; then
  echo "start_slurm: run as root (the daemons and /etc/slurm need it)" >&2
  exit 2
fi
case ${1:-} in
  --stop) stop slurmd slurmctld munged; exit 0 ;;
  "") ;;
  *) echo "usage: tools/start_slurm.sh [--stop]" >&2; exit 2 ;;
esac
mkdir -p "$started"
tools/install_packages.sh munge slurmctld slurmd slurm-client

# munge authenticates every Slurm message. The Debian package usually creates
# the key; munged refuses a key that others can read.
key=/etc/munge/munge.key
[[ -f $key ]] || { mungekey --create --keyfile="$key"; echo "start_slurm: created $key"; }
chown munge:munge "$key"; chmod 0600 "$key"
if ! munge -n < /dev/null 2>/dev/null | unmunge > /dev/null 2>&1; then
  install -d -o munge -g munge -m 0755 /run/munge
  runuser -u munge -- /usr/sbin/munged
  touch "$started/munged"
  echo "start_slurm: started munged"
fi

host=$(hostname -s)
mem=$(awk '/^MemTotal:/ { print int($2 / 1024 * 0.95) }' /proc/meminfo)
new=$(cat << EOF
$marker
ClusterName=fullslam
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
AuthType=auth/munge
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=${pidfile[slurmctld]}
SlurmdPidFile=${pidfile[slurmd]}
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SwitchType=switch/none
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=/var/log/slurm/jobcomp.log
SchedulerType=sched/backfill
SchedulerParameters=batch_sched_delay=0
EnforcePartLimits=ALL
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MinJobAge=5
SlurmdParameters=config_overrides
NodeName=$host NodeAddr=127.0.0.1 CPUs=$(nproc) RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
)
if [[ -f $conf ]] && ! grep -qxF "$marker" "$conf"; then
  echo "start_slurm: $conf exists and was not written by this script;" \
       "not overwriting it (move it away to use this script)" >&2
  exit 1
fi
if [[ ! -f $conf || $(< "$conf") != "$new" ]]; then
  mkdir -p /etc/slurm
  printf '%s\n' "$new" > "$conf"
  echo "start_slurm: wrote $conf (node $host)"
  # Slurm daemons read this file, so they are ours to restart on the new one.
  touch "$started/slurmd" "$started/slurmctld"
  stop slurmd slurmctld
fi

install -d -m 0755 /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
for d in slurmctld slurmd; do
  if ! pid_of "$d" > /dev/null; then
    "/usr/sbin/$d"
    touch "$started/$d"
    echo "start_slurm: started $d"
  fi
done

deadline=$(( SECONDS + 60 ))
while (( SECONDS < deadline )); do
  state=$(timeout 5 sinfo -h -n "$host" -o %T 2>/dev/null | head -1) || state=
  case $state in
    idle | mixed | allocated | completing) echo "start_slurm: node $host is $state"; exit 0 ;;
    down* | drain* | fail*)
      scontrol update nodename="$host" state=resume 2>/dev/null || true ;;
  esac
  sleep 1
done
echo "start_slurm: node $host not up after 60 s (state: ${state:-no answer})" >&2
for log in /var/log/munge/munged.log /var/log/slurm/slurmctld.log /var/log/slurm/slurmd.log; do
  echo "--- tail of $log" >&2
  tail -n 15 "$log" >&2 2>/dev/null || true
done
exit 1
