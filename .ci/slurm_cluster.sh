#!/usr/bin/env bash
# A one-node SLURM cluster on localhost, private to one folder: munge, MariaDB, slurmdbd (the
# Snakemake SLURM executor asks `sacct` for job states), slurmctld and slurmd, all on their own
# ports and sockets, so nothing of a site's /etc/slurm, /etc/munge or database is read or
# touched. Needs Debian's slurm-wlm, slurmdbd, munge and mariadb-server (`.ci/run` installs them).
#
#   .ci/slurm_cluster.sh up DIR     # start it; prints `export SLURM_CONF=DIR/slurm.conf`
#   .ci/slurm_cluster.sh down DIR   # stop every daemon it started
#
# The node has the machine's CPUs and memory (`slurmd -C`) and two GPUs declared as GRES over
# empty files in DIR (Slurm schedules them, nothing uses them), in the partitions of
# workflow/profiles/slurm: `cpu` (the default) and `gpu`. Jobs take the nice value of whoever
# submits them (PropagatePrioProcess). Daemons run as the calling user; their logs are in DIR.
# One path outside DIR: Slurm's default config path, /etc/slurm/slurm.conf, becomes a link to
# DIR/slurm.conf, because the Snakemake job step drops SLURM_CONF from the environment of the
# `srun` it runs inside each job (snakemake-executor-plugin-slurm#164). The script refuses to
# start when that path holds anything but its own link, and `down` removes the link.
set -euo pipefail

export PATH="$PATH:/usr/sbin:/sbin"  # the daemons, for a user whose PATH lacks them
usage() { echo "usage: $0 up|down DIR" >&2; exit 2; }
[ $# -eq 2 ] || usage
cmd=$1
dir=$(mkdir -p "$2" && cd "$2" && pwd)
base=${MOWM_SLURM_PORT:-16817}  # slurmctld; slurmd, slurmdbd and MariaDB take the next three

default_conf=${MOWM_SLURM_DEFAULT_CONF:-/etc/slurm/slurm.conf}

stop() {
    for name in slurmd slurmctld slurmdbd mariadb munged; do
        pidf="$dir/$name.pid"
        [ -f "$pidf" ] || continue
        pid=$(cat "$pidf")
        kill "$pid" 2>/dev/null || true
        for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
        kill -9 "$pid" 2>/dev/null || true
        rm -f "$pidf"
    done
    if [ -L "$default_conf" ] && [ "$(readlink "$default_conf")" = "$dir/slurm.conf" ]; then
        rm -f "$default_conf"
    fi
}

wait_for() {  # wait_for WHAT SECONDS CMD...: poll CMD until it succeeds
    local what=$1 secs=$2; shift 2
    for _ in $(seq $((secs * 5))); do "$@" >/dev/null 2>&1 && return 0; sleep 0.2; done
    echo "slurm_cluster: $what did not come up in ${secs}s (logs in $dir)" >&2
    tail -n 20 "$dir"/*.log >&2 || true
    stop
    exit 1
}

case "$cmd" in
down) stop; exit 0 ;;
up) ;;
*) usage ;;
esac

for prog in munged mungekey mariadb-install-db mariadbd slurmdbd slurmctld slurmd sbatch sacct; do
    command -v "$prog" >/dev/null || {
        echo "slurm_cluster: $prog not found: apt-get install slurm-wlm slurmdbd munge mariadb-server" >&2
        exit 1
    }
done
stop  # a cluster left by an earlier run of this folder
if [ -e "$default_conf" ] || [ -L "$default_conf" ]; then
    echo "slurm_cluster: $default_conf exists (a site's SLURM?): not starting a private one" >&2
    exit 1
fi
chmod 755 "$dir"
user=$(id -un)
host=$(hostname -s)
mkdir -p "$dir/state" "$dir/spool" "$dir/munge"
chmod 755 "$dir/munge"

# munge: a key of its own, a socket in DIR
[ -f "$dir/munge/munge.key" ] || mungekey --create --keyfile="$dir/munge/munge.key"
chmod 400 "$dir/munge/munge.key"
munged --force --key-file="$dir/munge/munge.key" --socket="$dir/munge/munge.sock" \
    --pid-file="$dir/munged.pid" --log-file="$dir/munged.log" --seed-file="$dir/munge/seed"
wait_for munged 10 munge --socket="$dir/munge/munge.sock" -n

# MariaDB: a data folder of its own, TCP on 127.0.0.1 only
if [ ! -d "$dir/db/mysql" ]; then
    mariadb-install-db --no-defaults --datadir="$dir/db" --user="$user" \
        --auth-root-authentication-method=normal --skip-test-db >"$dir/mariadb-install.log" 2>&1
fi
mariadbd --no-defaults --datadir="$dir/db" --user="$user" --socket="$dir/mysql.sock" \
    --port=$((base + 3)) --bind-address=127.0.0.1 --pid-file="$dir/mariadb.pid" \
    --log-error="$dir/mariadb.log" >>"$dir/mariadb.log" 2>&1 &
wait_for MariaDB 60 mariadb --no-defaults --socket="$dir/mysql.sock" -u root -e "SELECT 1"
mariadb --no-defaults --socket="$dir/mysql.sock" -u root -e "
    CREATE USER IF NOT EXISTS 'slurm'@'127.0.0.1' IDENTIFIED BY 'slurm';
    CREATE DATABASE IF NOT EXISTS slurm_acct_db;
    GRANT ALL ON slurm_acct_db.* TO 'slurm'@'127.0.0.1';"

auth="AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.sock"
cat >"$dir/slurmdbd.conf" <<EOF
$auth
DbdHost=$host
DbdAddr=127.0.0.1
DbdPort=$((base + 2))
SlurmUser=$user
StorageType=accounting_storage/mysql
StorageHost=127.0.0.1
StoragePort=$((base + 3))
StorageUser=slurm
StoragePass=slurm
StorageLoc=slurm_acct_db
LogFile=$dir/slurmdbd.log
PidFile=$dir/slurmdbd.pid
EOF
chmod 600 "$dir/slurmdbd.conf"

node=$(slurmd -C | head -n 1)
cat >"$dir/slurm.conf" <<EOF
ClusterName=mowm
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$base
SlurmdPort=$((base + 1))
$auth
SlurmUser=$user
SlurmdUser=$user
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=127.0.0.1
AccountingStoragePort=$((base + 2))
AccountingStoragePass=$dir/munge/munge.sock
PropagatePrioProcess=1
GresTypes=gpu
AccountingStorageTRES=gres/gpu
$node Gres=gpu:2 NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=cpu Nodes=$host Default=YES MaxTime=INFINITE State=UP
PartitionName=gpu Nodes=$host MaxTime=INFINITE State=UP
EOF
touch "$dir/gpu0" "$dir/gpu1"  # stand-ins for /dev/nvidia0 and 1
echo "NodeName=$host Name=gpu File=$dir/gpu[0-1]" >"$dir/gres.conf"
export SLURM_CONF="$dir/slurm.conf"
mkdir -p "$(dirname "$default_conf")"
ln -s "$dir/slurm.conf" "$default_conf"

slurmdbd
wait_for slurmdbd 30 sacctmgr -n list cluster
slurmctld
wait_for slurmctld 30 scontrol ping
slurmd
wait_for "the node" 60 bash -c "sinfo -h -N -o %t | grep -qvx 'unk\*\?'"
# a node an earlier start of this folder drained (its state is kept in DIR/state) serves again
scontrol update NodeName="$host" State=RESUME >/dev/null 2>&1 || true
wait_for "the node" 60 bash -c "sinfo -h -N -o %t | grep -qx idle"
echo "export SLURM_CONF=$dir/slurm.conf"
