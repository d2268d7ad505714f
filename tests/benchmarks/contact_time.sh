#!/usr/bin/env bash
# collisionDetection OVERLAP against CONTACT_TIME on the dilute charged gas where the overlap
# rule sets the step (docs/physics.md, Collision detection): N = 250, packing fraction 0.01,
# T0 = 1.3, Gamma = 1 at T0, elastic, to t = 300, on one engine thread. Each mode runs REPEATS
# times in alternation (the same seed); prints the medians of steps, wall seconds, collisions,
# steps per collision and |Delta E| / E_kin, and the ratios. Name the CPU when quoting the figures.
#   tests/benchmarks/contact_time.sh BIN_DIR [REPEATS]   (default 3)
set -euo pipefail
bin=$(cd "$1" && pwd)
repeats=${2:-3}
dir=$(mktemp -d "${TMPDIR:-/tmp}/granq-contact-time.XXXXXX")
trap 'rm -rf "$dir"' EXIT
# q^2 = a T0 with the Wigner-Seitz radius a = (3 / (4 pi n))^(1/3), n = 6 nu / pi (d = 1).
charge=$(python3 -c 'import math; n = 6 * 0.01 / math.pi; print(math.sqrt((3 / (4 * math.pi * n)) ** (1 / 3) * 1.3))')
for mode in OVERLAP CONTACT_TIME; do
  cat > "$dir/$mode.json" << EOF
{"particles": 250, "packingFraction": 0.01, "charge": $charge, "temperature": 1.3, "seed": 1,
 "collisionDetection": "$mode", "stop": {"time": 300},
 "output": {"telemetryEvery": 1000000, "rdfEvery": 0, "checkpointEvery": 0}}
EOF
done
for k in $(seq "$repeats"); do
  for mode in OVERLAP CONTACT_TIME; do
    out="$dir/$mode-$k"
    start=$(date +%s.%N)
    "$bin/granq-sim" --quiet --threads 1 --out "$out" "$dir/$mode.json" > /dev/null
    end=$(date +%s.%N)
    echo "$mode $(python3 -c "print($end - $start)")" >> "$dir/times"
  done
done
python3 - "$dir" "$repeats" << 'PYEOF'
import csv, statistics, sys
d, repeats = sys.argv[1], int(sys.argv[2])
times = {}
for line in open(f"{d}/times"):
    mode, t = line.split()
    times.setdefault(mode, []).append(float(t))
result = {}
for mode in ("OVERLAP", "CONTACT_TIME"):
    rows = list(csv.DictReader(open(f"{d}/{mode}-1/telemetry.csv")))
    first, last = rows[0], rows[-1]
    drift = abs(float(last["total_energy"]) - float(first["total_energy"])) / float(last["kinetic_energy"])
    result[mode] = (int(last["step"]), statistics.median(times[mode]), int(last["collisions"]), drift)
    print(f"{mode:13s} steps {result[mode][0]:8d}  wall {result[mode][1]:7.2f} s (median of {repeats})"
          f"  collisions {result[mode][2]:5d}  steps/collision {result[mode][0] / max(result[mode][2], 1):6.1f}"
          f"  |dE|/E_kin {drift:.1e}")
o, c = result["OVERLAP"], result["CONTACT_TIME"]
print(f"CONTACT_TIME: {o[0] / c[0]:.1f}x fewer steps, {o[1] / c[1]:.1f}x less wall time, "
      f"collision ratio {c[2] / o[2]:.3f}")
PYEOF
