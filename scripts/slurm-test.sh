#!/usr/bin/env bash
# The Slurm launcher's tests (tests/slurm.rs) against a real one-node Slurm cluster.
#
# Starts the cluster in a temporary folder: Debian's slurm-wlm and munge (installed when
# missing, as root with apt-get), a generated slurm.conf, munged, slurmctld and slurmd (each
# daemon in its own session, stopped by PID at the end, also on failure). Then runs the tests
# with SLURM_CONF set (they are #[ignore]d in a plain cargo test: this script passes --ignored).
# Without root or apt-get this script prints SKIPPED with the reason (also into
# $CRITIC_SKIP_LOG, where scripts/test.sh collects skips) and exits 0.
#
# Usage: bash scripts/slurm-test.sh [FEATURES]   (scripts/test.sh passes its own features, so
# that the test build shares the suite's)
#        bash scripts/slurm-test.sh --binary [FEATURES]   builds the tests and prints the test
#        binary's path; with that path in SLURM_TEST_BIN, a later call runs it without cargo.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
print_binary=false
if [ "${1:-}" = --binary ]; then print_binary=true; shift; fi
features="${1:-ndarray,wgpu,fault-injection,rl}"

# The path of tests/slurm.rs's binary, built if need be.
test_binary() {
  cargo test --release --workspace --features "$features" --test slurm --no-run \
      --message-format=json \
    | python3 -c 'import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m["target"]["name"] == "slurm" \
            and m.get("executable"):
        print(m["executable"])'
}
if $print_binary; then test_binary; exit 0; fi

skip() {
  local line="SKIPPED [slurm] the Slurm tests: $*"
  echo "$line"
  if [ -n "${CRITIC_SKIP_LOG:-}" ]; then echo "$line" >> "$CRITIC_SKIP_LOG"; fi
  exit 0
}

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null; then
    skip "slurm-wlm and munge are not installed, and there is no root apt-get to install them (apt-get install slurm-wlm munge)"
  fi
  echo "slurm-test.sh: installing slurm-wlm and munge"
  apt-get install -y --no-install-recommends slurm-wlm munge >/dev/null 2>&1 \
    || { apt-get update >/dev/null 2>&1 \
         && apt-get install -y --no-install-recommends slurm-wlm munge >/dev/null 2>&1; } \
    || skip "apt-get could not install slurm-wlm and munge"
fi
[ "$(id -u)" = 0 ] || skip "the Slurm daemons of the test cluster run as root"

dir=$(mktemp -d /tmp/critic-slurm.XXXXXX)
pids=()
munged_pid=""
stop_cluster() {
  for p in "${pids[@]}" $munged_pid; do kill "$p" 2>/dev/null || true; done
  sleep 1
  for p in "${pids[@]}" $munged_pid; do kill -9 "$p" 2>/dev/null || true; done
  rm -rf "$dir"
}
trap stop_cluster EXIT

# munge: its run folder is missing on a fresh machine; the package made the key.
mkdir -p /run/munge
chown munge:munge /run/munge
chmod 755 /run/munge
[ -f /etc/munge/munge.key ] || mungekey --create --force
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
  su -s /bin/sh munge -c /usr/sbin/munged
  sleep 0.5
  munged_pid=$(cat /run/munge/munged.pid 2>/dev/null || true)
  munge -n | unmunge >/dev/null || skip "munged did not start"
fi

node=$(hostname -s)
memory=$(( $(free -m | awk '/^Mem:/ {print $2}') - 512 ))
cpus=$(nproc)
mkdir -p "$dir/state" "$dir/spool" "$dir/log"
cat > "$dir/slurm.conf" <<CONF
ClusterName=ci
SlurmctldHost=$node(127.0.0.1)
SlurmUser=root
AuthType=auth/munge
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$dir/log/jobcomp.log
MpiDefault=none
SwitchType=switch/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
ReturnToService=2
MailProg=/bin/true
KillWait=30
MinJobAge=600
InactiveLimit=0
NodeName=$node NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$memory State=UNKNOWN
PartitionName=debug Nodes=$node Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$dir/slurm.conf"
setsid slurmctld -D -c -f "$SLURM_CONF" >"$dir/log/slurmctld.out" 2>&1 &
pids+=($!)
setsid slurmd -D -c -f "$SLURM_CONF" -N "$node" >"$dir/log/slurmd.out" 2>&1 &
pids+=($!)
for _ in $(seq 1 60); do
  if sinfo -h -o %t 2>/dev/null | grep -q idle; then break; fi
  sleep 0.5
done
sinfo -h -o %t | grep -q idle || { tail -20 "$dir"/log/*; skip "the test cluster's node did not come up"; }
echo "slurm-test.sh: a one-node cluster ($node, $cpus CPUs) is up; SLURM_CONF=$SLURM_CONF"

bin="${SLURM_TEST_BIN:-$(test_binary)}"
"$bin" --ignored --test-threads 1 --nocapture
