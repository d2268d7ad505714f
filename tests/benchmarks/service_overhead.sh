#!/usr/bin/env bash
# What granqd adds to a run's wall time, against granq-sim on the same spec (the target: < 3 %).
# Both run the engine on one thread; they alternate, REPS times each, and the medians are
# compared. The service time is the user's: from `granq submit --watch` to its exit (submit,
# scheduling, the run with its SQLite commits and telemetry stream, the final state).
#   tests/benchmarks/service_overhead.sh [SPEC.json]   (default deploy/specs/default.json)
#   REPS=5 by default; BIN=build/bin.
set -euo pipefail
cd "$(dirname "$0")/../.."
BIN=${BIN:-build/bin}
SPEC=${1:-deploy/specs/default.json}
REPS=${REPS:-5}
[ -x "$BIN/granq-sim" ] && [ -x "$BIN/granqd" ] && [ -x "$BIN/granq" ] || bash deploy/setup.sh
WORK=$(mktemp -d "${TMPDIR:-/tmp}/granq-overhead.XXXXXX")
PORT=${GRANQ_PORT:-$((51000 + RANDOM % 800))}
export GRANQ_SERVER=127.0.0.1:$PORT
"$BIN/granqd" --listen "$GRANQ_SERVER" --data-dir "$WORK/data" --workers 1 2> "$WORK/granqd.log" &
DAEMON=$!
trap 'kill -TERM $DAEMON 2>/dev/null; wait $DAEMON 2>/dev/null || true; rm -rf "$WORK"' EXIT
for _ in $(seq 100); do
  "$BIN/granq" list > /dev/null 2>&1 && break
  sleep 0.1
done

now() { date +%s.%N; }
sim_times=() svc_times=()
for rep in $(seq "$REPS"); do
  t0=$(now)
  "$BIN/granq-sim" "$SPEC" --out "$WORK/sim-$rep" --threads 1 --quiet > /dev/null
  t1=$(now)
  "$BIN/granq" submit "$SPEC" --watch > "$WORK/watch-$rep.txt"
  t2=$(now)
  sim_times+=("$(awk -v a="$t0" -v b="$t1" 'BEGIN {print b - a}')")
  svc_times+=("$(awk -v a="$t1" -v b="$t2" 'BEGIN {print b - a}')")
  printf 'rep %d: granq-sim %.2f s, granqd %.2f s\n' "$rep" "${sim_times[-1]}" "${svc_times[-1]}"
done
median() { printf '%s\n' "$@" | sort -g | awk '{a[NR] = $1} END {print (NR % 2) ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2}'; }
ms=$(median "${sim_times[@]}")
mv=$(median "${svc_times[@]}")
printf 'spec %s, %d repetitions: granq-sim median %.2f s, granqd median %.2f s, overhead %+.1f %%\n' \
  "$SPEC" "$REPS" "$ms" "$mv" "$(awk -v s="$ms" -v v="$mv" 'BEGIN {print 100 * (v / s - 1)}')"
