#!/usr/bin/env bash
# granqd --executor slurm against a real one-node cluster (deploy/slurm/dev-cluster.sh), through
# real processes only: the daemons, the granq client, Slurm's commands. Beside it, a granqd with
# the local executor runs the same specs; the outputs must agree byte for byte (same machine, so
# the same kernels: bit identity holds).
#   1. a run: SUCCEEDED, telemetry, g(r) and the last snapshot equal to the local run's, its
#      stream (granq watch, from the submit) contiguous from seq 0 to the end;
#   2. a study of 2 points x 2 replicas: one job array, every run SUCCEEDED;
#   3. granq cancel of a running job: CANCELLED, with a last sample;
#   4. scancel from outside: FAILED, saying so;
#   5. kill -9 of the job's engine (a node failure): submitted again from the last checkpoint,
#      SUCCEEDED, telemetry and a stream followed across the failure contiguous, equal to the
#      local run's;
#   6. kill -9 of granqd while a job runs and another is pending, then a restart: both jobs
#      reattached and SUCCEEDED, the first equal to the local run (its stream reconnected across
#      the restart without a gap or a duplicate), and no job submitted twice;
#   7. slurmctld stopped and started again under a running job: not resubmitted, SUCCEEDED.
# Needs root (slurmd), like the cluster.
#   slurm_executor_test.sh SOURCE_DIR BIN_DIR
set -euo pipefail
src="$1"
bin="$2"
cluster="$src/deploy/slurm/dev-cluster.sh"
dir=$(mktemp -d "${TMPDIR:-/tmp}/granq-slurm-exec.XXXXXX")
chmod 0755 "$dir"
export GRANQ_SLURMCTLD_PORT=$((17600 + RANDOM % 400 * 2))
export GRANQ_SLURMD_PORT=$((GRANQ_SLURMCTLD_PORT + 1))
slurm_port=$((52000 + RANDOM % 1000))
local_port=$((slurm_port + 1000))
SLURMD_PID=
LOCALD_PID=

fail() {
  echo "slurm_executor_test: $*" >&2
  for log in "$dir"/granqd-slurm*.log "$dir"/cluster/log/slurmctld.log; do
    [ -f "$log" ] && { echo "--- $log" >&2; tail -40 "$log" >&2; }
  done
  exit 1
}
cleanup() {
  [ -n "$SLURMD_PID" ] && kill -TERM "$SLURMD_PID" 2> /dev/null || true
  [ -n "$LOCALD_PID" ] && kill -TERM "$LOCALD_PID" 2> /dev/null || true
  wait 2> /dev/null || true
  bash "$cluster" down "$dir/cluster" > /dev/null 2>&1 || true
  rm -rf "$dir"
}
trap cleanup EXIT

eval "$(bash "$cluster" up "$dir/cluster")" || fail "the cluster did not come up"
mkdir -p "$dir/shared"

start_slurm_daemon() {
  "$bin/granqd" --listen "127.0.0.1:$slurm_port" --data-dir "$dir/data-slurm" \
    --executor slurm --shared-dir "$dir/shared" --max-requeue 2 --log-level debug \
    2>> "$dir/granqd-slurm.log" &
  SLURMD_PID=$!
  for _ in $(seq 200); do
    "$bin/granq" --server "127.0.0.1:$slurm_port" list > /dev/null 2>&1 && return 0
    kill -0 "$SLURMD_PID" 2> /dev/null || fail "granqd --executor slurm exited"
    sleep 0.1
  done
  fail "granqd --executor slurm did not answer"
}
start_slurm_daemon
"$bin/granqd" --listen "127.0.0.1:$local_port" --data-dir "$dir/data-local" --workers 2 \
  2> "$dir/granqd-local.log" &
LOCALD_PID=$!
for _ in $(seq 200); do
  "$bin/granq" --server "127.0.0.1:$local_port" list > /dev/null 2>&1 && break
  sleep 0.1
done

S() { "$bin/granq" --server "127.0.0.1:$slurm_port" "$@"; }
L() { "$bin/granq" --server "127.0.0.1:$local_port" "$@"; }
field() { python3 -c "import json,sys; d=json.load(sys.stdin); print(d$1)"; }
submit() { "$@" --json | field "['id']"; }
state() { "$@" --json | field ".get('state', '')"; }
# Waits until run $2 of client $1 is in state $3 (at most $4 s, default 120).
wait_state() {
  local deadline=$((SECONDS + ${4:-120})) now
  while ((SECONDS < deadline)); do
    now=$(state "$1" show "$2")
    [ "$now" = "$3" ] && return 0
    case "$now" in SUCCEEDED | FAILED | CANCELLED) fail "run $2 is $now, not $3: $("$1" show "$2")" ;; esac
    sleep 0.2
  done
  fail "run $2 is $(state "$1" show "$2") after ${4:-120} s, not $3"
}
job_of() { squeue -h -r --states=all -u "$(id -un)" --name="granq-$1-${2:-0}" -o %i | head -1; }
jobs_named() { squeue -h -r --states=all -u "$(id -un)" --name="$1" -o %i | wc -l; }
# Telemetry of a run as CSV: contiguous seqs from 0, returned in $3.
telemetry() {
  "$1" telemetry "$2" --csv "$3"
  python3 - "$3" << 'EOF' || fail "telemetry of $2 is not contiguous"
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
seqs = [int(r["seq"]) for r in rows]
assert seqs == list(range(len(seqs))), seqs[:10]
EOF
}
# Follows run $1's stream into $dir/watch-$2.jsonl in the background (WATCHER = its pid).
watch_run() {
  S --json watch "$1" > "$dir/watch-$2.jsonl" 2> "$dir/watch-$2.err" &
  WATCHER=$!
}
# The stream of $2 (run $1) ended with the run, its seqs 0, 1, ... each once, as many as stored.
check_stream() {
  local deadline=$((SECONDS + 60))
  while kill -0 "$WATCHER" 2> /dev/null; do
    ((SECONDS < deadline)) || fail "$2: the stream of run $1 did not end"
    sleep 0.1
  done
  wait "$WATCHER" || true
  python3 - "$dir/watch-$2.jsonl" "$(S show "$1" --json | field ".get('telemetrySamples', 0)")" \
    << 'EOF' || fail "$2: the stream of run $1 is not contiguous from seq 0"
import json, sys
seqs = [int(json.loads(l)["seq"]) for l in open(sys.argv[1]) if l.startswith("{")]
assert seqs == list(range(len(seqs))), (seqs[:5], len(seqs))
assert len(seqs) == int(sys.argv[2]), (len(seqs), sys.argv[2])
EOF
  echo "$2: streamed $(grep -c '^{' "$dir/watch-$2.jsonl") samples, seq 0 on, each once"
}
same_outputs() {  # $1 slurm run, $2 local run, $3 label
  telemetry S "$1" "$dir/$3-slurm.csv"
  telemetry L "$2" "$dir/$3-local.csv"
  cmp -s "$dir/$3-slurm.csv" "$dir/$3-local.csv" || {
    diff "$dir/$3-slurm.csv" "$dir/$3-local.csv" | head -5 >&2
    fail "$3: telemetry of Slurm run $1 differs from local run $2"
  }
  S rdf "$1" --csv "$dir/$3-rdf-slurm.csv" > /dev/null
  L rdf "$2" --csv "$dir/$3-rdf-local.csv" > /dev/null
  cmp -s "$dir/$3-rdf-slurm.csv" "$dir/$3-rdf-local.csv" || fail "$3: g(r) differs"
  S snapshot "$1" --xyz "$dir/$3-slurm.xyz" > /dev/null
  L snapshot "$2" --xyz "$dir/$3-local.xyz" > /dev/null
  cmp -s "$dir/$3-slurm.xyz" "$dir/$3-local.xyz" || fail "$3: the last snapshot differs"
  echo "$3: telemetry ($(($(wc -l < "$dir/$3-slurm.csv") - 1)) samples), g(r) and snapshot" \
    "equal to the local run's"
}

spec() {  # $1 file, $2 steps, $3 seed
  cat > "$1" << EOF
{"name": "slurm-test", "particles": 400, "packingFraction": 0.1, "charge": 0.5,
 "restitution": 0.9, "seed": $3, "stop": {"steps": $2},
 "output": {"telemetryEvery": 25, "rdfEvery": 500, "snapshotEvery": 1000,
            "checkpointEvery": 500}}
EOF
}
spec "$dir/short.json" 2000 1
spec "$dir/long.json" 400000 2
spec "$dir/medium.json" 60000 3

# 1. One run, against the local executor.
t0=$(date +%s%N)
run=$(submit S submit "$dir/short.json")
watch_run "$run" run
local_run=$(submit L submit "$dir/short.json")
wait_state S "$run" SUCCEEDED
echo "1. run $run SUCCEEDED through Slurm in $((($(date +%s%N) - t0) / 1000000)) ms" \
  "(job $(job_of "$run"))"
wait_state L "$local_run" SUCCEEDED
[ "$(S show "$run" --json | field "['executor'] + ' ' + d['jobId']")" = "slurm $(job_of "$run")" ] ||
  fail "run $run does not name its job: $(S show "$run")"
[ "$(L show "$local_run" --json | field "['executor']")" = local ] || fail "local run: no executor"
same_outputs "$run" "$local_run" "run"
check_stream "$run" run

# 2. A study: one job array.
cat > "$dir/study.json" << EOF
{"name": "slurm-study", "base": $(cat "$dir/short.json"),
 "vary": [{"field": "charge", "values": [0.0, 0.5]}], "replicas": 2}
EOF
study=$(S study submit "$dir/study.json" --json | field "['id']")
deadline=$((SECONDS + 180))
until [ "$(S study show "$study" --json | field "['state']")" = "SUCCEEDED" ]; do
  ((SECONDS < deadline)) || fail "study $study: $(S study show "$study")"
  sleep 0.5
done
arrays=$(squeue -h -r --states=all -u "$(id -un)" -o "%i %j" | grep -c "_[0-9]* granq-$study-" || true)
[ "$arrays" = 4 ] || fail "study $study: $arrays array tasks, expected 4"
echo "2. study $study: 4 runs SUCCEEDED as one job array"

# 3. granq cancel.
run=$(submit S submit "$dir/long.json")
wait_state S "$run" RUNNING
sleep 1
S cancel "$run" > /dev/null
wait_state S "$run" CANCELLED 60
samples=$(S show "$run" --json | field ".get('telemetrySamples', 0)")
((samples > 1)) || fail "cancelled run $run has $samples samples"
telemetry S "$run" "$dir/cancelled.csv"
echo "3. granq cancel: run $run CANCELLED with $samples samples"

# 4. scancel from outside.
run=$(submit S submit "$dir/long.json")
wait_state S "$run" RUNNING
scancel "$(job_of "$run")"
wait_state S "$run" FAILED 60
error=$(S show "$run" --json | field "['error']")
grep -q "cancelled outside granq" <<< "$error" || fail "scancel: error is '$error'"
echo "4. scancel: run $run FAILED: $error"

# 5. The engine of a job killed (a node failure).
run=$(submit S submit "$dir/medium.json")
watch_run "$run" requeued
local_run=$(submit L submit "$dir/medium.json")
wait_state S "$run" RUNNING
deadline=$((SECONDS + 60))
until (($(S show "$run" --json | field ".get('step', 0)") > 2000)); do
  ((SECONDS < deadline)) || fail "run $run makes no progress"
  sleep 0.2
done
pkill -9 -f "granq-sim --worker $dir/shared/runs/$run " || fail "no engine process of $run"
wait_state S "$run" SUCCEEDED 240
S show "$run" --json | grep -q "submitted again (attempt 2)" || fail "run $run: no requeue warning"
# The samples attempt 2 recomputed from its checkpoint (none, if the kill came just after one)
# agree with the stored ones: no warning says otherwise.
! S show "$run" --json | grep -q "not bit for bit" || fail "run $run: recomputed samples differ"
wait_state L "$local_run" SUCCEEDED 240
same_outputs "$run" "$local_run" "requeued"
check_stream "$run" requeued
echo "5. kill -9 of the engine: run $run resubmitted as job $(job_of "$run" 1), SUCCEEDED"

# 6. kill -9 of granqd with a job running and one pending.
run=$(submit S submit "$dir/medium.json")
watch_run "$run" restarted  # reconnects with the next seq while granqd is down
local_run=$(submit L submit "$dir/medium.json")
wait_state S "$run" RUNNING
cat > "$dir/wide.json" << EOF
{"name": "wide", "particles": 400, "packingFraction": 0.1, "seed": 4, "stop": {"steps": 500},
 "resources": {"cores": $(nproc)}}
EOF
pending=$(submit S submit "$dir/wide.json")  # the whole node: pends while the other runs
[ "$(state S show "$pending")" = QUEUED ] || fail "run $pending: $(S show "$pending")"
sleep 2
kill -9 "$SLURMD_PID"
wait "$SLURMD_PID" 2> /dev/null || true
sleep 2
start_slurm_daemon
grep -q "reattached to Slurm job" "$dir/granqd-slurm.log" || fail "no reattach in the log"
wait_state S "$run" SUCCEEDED 240
[ "$(jobs_named "granq-$run-0")" = 1 ] || fail "run $run: $(jobs_named "granq-$run-0") jobs"
[ -z "$(job_of "$run" 1)" ] || fail "run $run was submitted again after the restart"
wait_state S "$pending" SUCCEEDED 240
[ "$(jobs_named "granq-$pending-0")" = 1 ] || fail "pending run $pending submitted twice"
wait_state L "$local_run" SUCCEEDED 240
same_outputs "$run" "$local_run" "restarted"
check_stream "$run" restarted
echo "6. kill -9 of granqd: run $run reattached and SUCCEEDED, $pending reattached and SUCCEEDED"
# 7. The controller goes away for a while (a restart, a failover) while a job runs: squeue
#    fails, nothing is judged on it, the job is not submitted again, and the run SUCCEEDS.
run=$(submit S submit "$dir/medium.json")
wait_state S "$run" RUNNING
kill -TERM "$(cat "$dir/cluster/run/slurmctld.pid")"
for _ in $(seq 100); do scontrol ping > /dev/null 2>&1 || break; sleep 0.1; done
sleep 4  # a few polls without a controller
slurmctld -f "$SLURM_CONF"  # as dev-cluster.sh starts it (its `up` waits for an idle node)
for _ in $(seq 300); do scontrol ping > /dev/null 2>&1 && break; sleep 0.1; done
scontrol ping > /dev/null 2>&1 || fail "the controller did not come back"
wait_state S "$run" SUCCEEDED 240
[ "$(jobs_named "granq-$run-0")" = 1 ] || fail "run $run: $(jobs_named "granq-$run-0") jobs"
[ -z "$(job_of "$run" 1)" ] || fail "run $run was submitted again while the controller was down"
echo "7. slurmctld restarted under a running job: run $run SUCCEEDED, one job"
echo "slurm_executor_test: all passed"
