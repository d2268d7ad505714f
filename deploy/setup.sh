#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine for granq and builds it; idempotent.
#   deploy/setup.sh          install missing packages, configure and build into build/
#   deploy/setup.sh --test   the same (plus chromium for the dashboard's browser test), then run
#                            the whole test suite with CTest
# Environment: BUILD_DIR (default build), BUILD_TYPE (default Release), JOBS (default nproc).
set -euo pipefail
cd "$(dirname "$0")/.."

BUILD_DIR=${BUILD_DIR:-build}
BUILD_TYPE=${BUILD_TYPE:-Release}
JOBS=${JOBS:-$(nproc)}
run_tests=0
for arg in "$@"; do
  case "$arg" in
    --test) run_tests=1 ;;
    -h|--help) sed -n '2,6p' "$0"; exit 0 ;;
    *) echo "setup.sh: unknown argument $arg" >&2; exit 2 ;;
  esac
done

# Every Debian package the build, the tests and the benchmarks need.
PACKAGES=(
  build-essential cmake ninja-build ccache pkg-config git
  libeigen3-dev libfftw3-dev
  libprotobuf-dev protobuf-compiler
  libgrpc++-dev libgrpc-dev protobuf-compiler-grpc grpc-proto
  libsqlite3-dev sqlite3 libssl-dev openssl
  libcpp-httplib-dev libcli11-dev gnuplot-nox help2man
  libgtest-dev libgmock-dev libbenchmark-dev
)
# The dashboard's build runs `npm ci` (Node.js >= 18): Debian's nodejs and npm, unless a node and
# an npm are on PATH already (NodeSource's nodejs, say, which brings its own npm).
command -v node >/dev/null 2>&1 || PACKAGES+=(nodejs)
command -v npm >/dev/null 2>&1 || PACKAGES+=(npm)
# The dashboard's browser test (CTest DashboardBrowser) drives Debian's headless chromium.
if ((run_tests)); then PACKAGES+=(chromium); fi
# CTest AseReadsSnapshots reads granq's snapshots back with ASE, by Debian's /usr/bin/python3.
if ((run_tests)); then PACKAGES+=(python3-ase); fi
# The Python client's tests (CTest PythonClient): its dependencies and pytest.
if ((run_tests)); then PACKAGES+=(python3-grpcio python3-protobuf python3-pandas python3-pytest); fi
# The example notebook, executed by CTest PythonNotebookRuns.
if ((run_tests)); then PACKAGES+=(python3-nbconvert python3-ipykernel python3-matplotlib); fi
# CTest SlurmDevClusterRunsJobs brings up the one-node cluster of deploy/slurm/dev-cluster.sh.
if ((run_tests)); then PACKAGES+=(slurmctld slurmd slurm-client munge); fi
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "setup.sh: installing ${missing[*]}"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE="$BUILD_TYPE" \
  -DCMAKE_CXX_COMPILER_LAUNCHER=ccache >/dev/null
cmake --build "$BUILD_DIR" -j "$JOBS"

if ((run_tests)); then
  # Physics tests use 2 OpenMP threads at most; run them one at a time on 2 cores.
  ctest --test-dir "$BUILD_DIR" --output-on-failure --timeout 900
fi
