#!/usr/bin/env bash
# `cmake --install` into a staging prefix: the three programs run from there (--help), the
# systemd unit lands where systemd looks for units, and its ExecStart names the program as
# installed under that prefix; man pages and the bash completion come along.
#   check_install.sh BUILD_DIR
set -euo pipefail
build=$1
stage=$(mktemp -d "${TMPDIR:-/tmp}/granq-install.XXXXXX")
trap 'rm -rf "$stage"' EXIT
cmake --install "$build" --prefix "$stage" > /dev/null
for program in granqd granq granq-sim; do
  [ -x "$stage/bin/$program" ] || { echo "missing: bin/$program"; exit 1; }
done
"$stage/bin/granqd" --help | grep -q -- "--data-dir" || { echo "granqd --help"; exit 1; }
"$stage/bin/granq" --help | grep -q "submit" || { echo "granq --help"; exit 1; }
unit="$stage/lib/systemd/system/granqd.service"
[ -f "$unit" ] || { echo "missing: lib/systemd/system/granqd.service"; exit 1; }
exec_start=$(sed -n 's/^ExecStart=\([^ ]*\).*/\1/p' "$unit")
[ "$exec_start" = "$stage/bin/granqd" ] || { echo "ExecStart is $exec_start"; exit 1; }
for file in man/man1/granq.1.gz man/man1/granq-sim.1.gz man/man8/granqd.8.gz \
            bash-completion/completions/granq; do
  [ -f "$stage/share/$file" ] || { echo "missing: share/$file"; exit 1; }
done
zcat "$stage/share/man/man1/granq.1.gz" | grep -q "snapshot" || { echo "granq.1 lacks the verbs"; exit 1; }
for file in LICENSE CITATION.cff physics.md service.md examples/granqd.conf.example \
            examples/tokens.example examples/specs/default.json; do
  [ -f "$stage/share/doc/granq/$file" ] || { echo "missing: share/doc/granq/$file"; exit 1; }
done
for file in __init__.py client.py errors.py v1/simulation_service_pb2.py \
            v1/simulation_service_pb2_grpc.py v1/run_spec_pb2.py v1/study_pb2.py; do
  [ -f "$stage/lib/python3/dist-packages/granq/$file" ] || { echo "missing: granq/$file"; exit 1; }
done
echo "installed and checked under $stage"
