#!/usr/bin/env bash
# Executes client/python/examples/cooling.ipynb (jupyter nbconvert --execute, Debian's
# python3-nbconvert and python3-ipykernel) against a granqd of its own, so that the example
# cannot rot: every cell must run, and its asserts (Haff's law for the uncharged gas, the
# charged one hotter, its contact shell emptier) must hold.
#   run_notebook.sh SOURCE_DIR BUILD_DIR
set -euo pipefail
src=$1
build=$2
work=$(mktemp -d "${TMPDIR:-/tmp}/granq-notebook.XXXXXX")
port=$((55000 + RANDOM % 1000))
"$build/bin/granqd" --listen "127.0.0.1:$port" --data-dir "$work/data" --workers 2 \
  2> "$work/granqd.log" &
daemon=$!
trap 'kill -TERM $daemon 2> /dev/null; wait $daemon 2> /dev/null || true; rm -rf "$work"' EXIT
for _ in $(seq 100); do
  "$build/bin/granq" --server "127.0.0.1:$port" list > /dev/null 2>&1 && break
  sleep 0.1
done
export GRANQ_SERVER=127.0.0.1:$port PYTHONPATH=$build/python MPLBACKEND=Agg
cp "$src/client/python/examples/cooling.ipynb" "$work/"  # the kernel runs in its directory
/usr/bin/python3 -m nbconvert --to notebook --execute --ExecutePreprocessor.timeout=600 \
  --output "$work/cooling.out.ipynb" "$work/cooling.ipynb" 2>&1 | grep -v "frozen modules\|0.00s"
ls "$work"/cooling-temperature.png "$work"/cooling-rdf.png > /dev/null
mkdir -p "$build/Testing/artifacts"
cp "$work"/cooling.out.ipynb "$work"/cooling-*.png "$build/Testing/artifacts/"
echo "executed; outputs in $build/Testing/artifacts/"
