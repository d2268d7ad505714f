#!/usr/bin/env bash
# A 2-thread granq-sim alone and with one core held by a busy process (README.md, "Shared
# cores"): minimum image, N = 500 and N = 2000, with granq's default OpenMP spin
# (src/granq/cli/openmp_waits.h) and with libgomp's own (GOMP_SPINCOUNT=300000). Prints the
# medians of REPEATS runs (ms per step) and contended / quiet throughput. Name the CPU when
# quoting the figures.
#   tests/benchmarks/contention.sh BIN_DIR [REPEATS]   (default 3)
set -euo pipefail
bin=$(cd "$1" && pwd)
repeats=${2:-3}
dir=$(mktemp -d "${TMPDIR:-/tmp}/granq-contention.XXXXXX")
hog=
trap '[ -n "$hog" ] && kill "$hog" 2> /dev/null; rm -rf "$dir"' EXIT
ms_per_step() {  # SPIN N STEPS
  local spec="$dir/n$2.json"
  echo "{\"particles\": $2, \"packingFraction\": 0.1, \"charge\": 1, \"seed\": 1, \"stop\": {\"steps\": $3}, \"output\": {\"telemetryEvery\": 1000000, \"rdfEvery\": 0, \"checkpointEvery\": 0}}" > "$spec"
  rm -rf "$dir/out"
  local start end
  start=$(date +%s.%N)
  if [ "$1" = default ]; then
    env -u GOMP_SPINCOUNT -u OMP_WAIT_POLICY "$bin/granq-sim" --quiet --threads 2 --out "$dir/out" "$spec" > /dev/null
  else
    env -u OMP_WAIT_POLICY GOMP_SPINCOUNT="$1" "$bin/granq-sim" --quiet --threads 2 --out "$dir/out" "$spec" > /dev/null
  fi
  end=$(date +%s.%N)
  python3 -c "print(($end - $start) / $3 * 1000)"
}
median() { python3 -c 'import statistics, sys; print(f"{statistics.median(map(float, sys.argv[1:])):.4f}")' "$@"; }
printf '%-6s %-16s %12s %12s %8s\n' N spin quiet_ms contended_ms ratio
for case in "500 20000" "2000 3000"; do
  set -- $case
  for spin in default 300000; do
    quiet=() contended=()
    for k in $(seq "$repeats"); do
      quiet+=("$(ms_per_step "$spin" "$1" "$2")")
      (while :; do :; done) &
      hog=$!
      contended+=("$(ms_per_step "$spin" "$1" "$2")")
      kill "$hog"
      wait "$hog" 2> /dev/null || true
      hog=
    done
    q=$(median "${quiet[@]}") c=$(median "${contended[@]}")
    printf '%-6s %-16s %12s %12s %8s\n' "$1" "$spin" "$q" "$c" "$(python3 -c "print(f'{$q / $c:.2f}')")"
  done
done
