#!/usr/bin/env bash
# The main job, end to end: start granqd on a fresh data dir (embedded SQLite), submit the
# default run with `granq submit --watch`, fetch its g(r) and last snapshot, stop the daemon.
#   deploy/demo.sh [SPEC.json]      (default: deploy/specs/default.json)
# Run deploy/setup.sh first (it builds build/bin/granqd and build/bin/granq).
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-build/bin}
SPEC=${1:-deploy/specs/default.json}
WORK=$(mktemp -d "${TMPDIR:-/tmp}/granq-demo.XXXXXX")
PORT=${GRANQ_PORT:-$((50100 + RANDOM % 800))}
HTTP_PORT=${GRANQ_HTTP_PORT:-$((PORT + 1000))}
export GRANQ_SERVER=127.0.0.1:$PORT

"$BIN/granqd" --listen "$GRANQ_SERVER" --http "127.0.0.1:$HTTP_PORT" --data-dir "$WORK/data" \
  2> "$WORK/granqd.log" &
DAEMON=$!
trap 'kill -TERM $DAEMON 2>/dev/null; wait $DAEMON 2>/dev/null || true' EXIT
for _ in $(seq 100); do
  "$BIN/granq" list > /dev/null 2>&1 && break
  sleep 0.1
done
echo "granqd is serving on $GRANQ_SERVER (data dir $WORK/data);" \
  "dashboard and metrics on http://127.0.0.1:$HTTP_PORT/"

"$BIN/granq" submit "$SPEC" --watch | tee "$WORK/watch.txt"
RUN=$(sed -n 's/^submitted run \([^ ]*\).*/\1/p' "$WORK/watch.txt")
"$BIN/granq" rdf "$RUN" --csv "$WORK/rdf.csv"
"$BIN/granq" snapshot "$RUN" --xyz "$WORK/snapshot.xyz"
"$BIN/granq" telemetry "$RUN" --csv "$WORK/telemetry.csv"
"$BIN/granq" plot "$RUN" --out "$WORK/plot.png"
echo "g(r): $WORK/rdf.csv   snapshot: $WORK/snapshot.xyz   telemetry: $WORK/telemetry.csv" \
  "  plot: $WORK/plot.png"
