#!/usr/bin/env bash
# granq against LAMMPS and GROMACS on the same configurations, and granq's scaling.
#   tests/benchmarks/lammps_side_by_side.sh            side by side: minimum image vs coul/cut
#                                                      (N=1000), Ewald (N=1000), PPPM at measured
#                                                      errors ~1e-4 and ~1e-5 (N=8000, 64000),
#                                                      with GROMACS PME (mixed and double) there
#   tests/benchmarks/lammps_side_by_side.sh --large    the same plus PPPM at N=216000
#   tests/benchmarks/lammps_side_by_side.sh --quick    smoke test: N=1000 only, once (~3 min)
#   tests/benchmarks/lammps_side_by_side.sh --scaling  granq-sim alone, N=1e3..1e6 per solver;
#                                                      writes the table into README.md
#   --only-n=8000[,64000]  only the cases with these N (README.md untouched)
#   --no-gromacs           LAMMPS and granq only
# Prints a markdown table and writes it to $RESULTS (default build/bench-lammps/side_by_side.md,
# or scaling.md), with every number in the .json beside it; all but --quick and --only-n also
# replace the table between the lammps-table (or scaling-table) markers in README.md.
# Environment: REPS (repetitions, default 3), TARGET (seconds per timed run, default 2),
# BUILD_DIR (default build), WORKDIR (scratch, default $BUILD_DIR/bench-lammps/work),
# GRANQ_KERNELS (auto or portable: granq-sim --kernels, portable = what a CPU without AVX-512
# runs, to measure that kind on an AVX-512 machine; its tables go to README's *-portable markers).
# Installs what it needs from Debian (lammps, openmpi-bin, gromacs, g++, python3, python3-numpy,
# time) and builds granq with deploy/setup.sh if build/bin/granq-sim is missing.
set -euo pipefail
cd "$(dirname "$0")/../.."

BUILD_DIR=${BUILD_DIR:-build}
mode=side_by_side
gromacs=yes
extra=()
for arg in "$@"; do
  case "$arg" in
    --quick) extra+=(--quick) ;;
    --large) extra+=(--large) ;;
    --scaling) mode=scaling; extra+=(--scaling) ;;
    --only-n=*) extra+=("$arg") ;;
    --no-gromacs) gromacs=no; extra+=(--no-gromacs) ;;
    -h|--help) sed -n '2,19p' "$0"; exit 0 ;;
    *) echo "lammps_side_by_side.sh: unknown argument $arg" >&2; exit 2 ;;
  esac
done

SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO=sudo
PACKAGES=(python3 python3-numpy time)
[ "$mode" = scaling ] || PACKAGES+=(lammps openmpi-bin)
# gmx and gmx_d; g++ builds the small preload shim mdrun needs where the CPUID flags hide rdtscp.
[ "$mode" = scaling ] || [ "$gromacs" = no ] || PACKAGES+=(gromacs g++)
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "lammps_side_by_side.sh: installing ${missing[*]}" >&2
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

if [ ! -x "$BUILD_DIR/bin/granq-sim" ]; then
  echo "lammps_side_by_side.sh: building granq (deploy/setup.sh)" >&2
  BUILD_DIR="$BUILD_DIR" bash deploy/setup.sh
fi

# Debian's interpreter, which has python3-numpy (a python3 earlier on PATH may not).
PYTHON=/usr/bin/python3
[ -x "$PYTHON" ] || PYTHON=python3

OUT_DIR="$BUILD_DIR/bench-lammps"
WORKDIR=${WORKDIR:-$OUT_DIR/work}
RESULTS=${RESULTS:-$OUT_DIR/$mode.md}
mkdir -p "$OUT_DIR" "$WORKDIR"
args=(--granq-sim "$BUILD_DIR/bin/granq-sim" --lmp "$(command -v lmp || echo lmp)"
      --gmx "$(command -v gmx || echo gmx)" --gmx-d "$(command -v gmx_d || echo gmx_d)"
      --workdir "$WORKDIR" --results "$RESULTS" --readme README.md)
[ -z "${REPS:-}" ] || args+=(--reps "$REPS")
[ -z "${TARGET:-}" ] || args+=(--target "$TARGET")
# portable: README's tables of their own (the lammps-table-portable and scaling-table-portable
# markers), beside the machine's own.
[ -z "${GRANQ_KERNELS:-}" ] || args+=(--granq-kernels "$GRANQ_KERNELS")
start=$(date +%s)
"$PYTHON" tests/benchmarks/side_by_side.py "${args[@]}" "${extra[@]}"
echo "lammps_side_by_side.sh: $(( $(date +%s) - start )) s; table in $RESULTS" >&2
