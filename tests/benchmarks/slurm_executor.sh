#!/usr/bin/env bash
# What the Slurm executor costs against the local one, measured in the same run on a development
# cluster of its own (deploy/slurm/dev-cluster.sh): RUNS short runs one after another on each of
# a granqd --executor slurm and a granqd --executor local, and one slow run followed live.
# Prints medians:
#   - submit to RUNNING, as a client polling `granq show` sees it;
#   - submit to SUCCEEDED of a short run; the difference of the medians is the overhead per run;
#   - the telemetry delay: from a sample's record appearing in the job's journal (the file the
#     job writes in --shared-dir, polled every 2 ms) to the sample's line from `granq watch`.
# Needs root (slurmd). Name the CPU when quoting the figures.
#   tests/benchmarks/slurm_executor.sh BIN_DIR [RUNS]   (default 10)
set -euo pipefail
bin=$(cd "$1" && pwd)
runs=${2:-10}
src=$(cd "$(dirname "$0")/../.." && pwd)
dir=$(mktemp -d "${TMPDIR:-/tmp}/granq-slurm-bench.XXXXXX")
chmod 0755 "$dir"
export GRANQ_SLURMCTLD_PORT=$((18400 + RANDOM % 400 * 2))
export GRANQ_SLURMD_PORT=$((GRANQ_SLURMCTLD_PORT + 1))
slurm_port=$((53000 + RANDOM % 1000))
local_port=$((slurm_port + 1000))
pids=()
cleanup() {
  for pid in "${pids[@]}"; do kill -TERM "$pid" 2> /dev/null || true; done
  wait 2> /dev/null || true
  bash "$src/deploy/slurm/dev-cluster.sh" down "$dir/cluster" > /dev/null 2>&1 || true
  rm -rf "$dir"
}
trap cleanup EXIT
eval "$(bash "$src/deploy/slurm/dev-cluster.sh" up "$dir/cluster")"
mkdir -p "$dir/shared"
"$bin/granqd" --listen "127.0.0.1:$slurm_port" --data-dir "$dir/data-slurm" --executor slurm \
  --shared-dir "$dir/shared" 2> "$dir/granqd-slurm.log" &
pids+=($!)
"$bin/granqd" --listen "127.0.0.1:$local_port" --data-dir "$dir/data-local" --workers 2 \
  2> "$dir/granqd-local.log" &
pids+=($!)
for port in "$slurm_port" "$local_port"; do
  for _ in $(seq 200); do
    "$bin/granq" --server "127.0.0.1:$port" list > /dev/null 2>&1 && break
    sleep 0.1
  done
done
echo "CPU: $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) cores;" \
  "$(grep -q avx512f /proc/cpuinfo && echo AVX-512 || echo AVX2)"

python3 - "$bin/granq" "$slurm_port" "$local_port" "$dir" "$runs" << 'EOF'
import json, os, statistics, struct, subprocess, sys, threading, time

granq, slurm_port, local_port, work, runs = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], int(sys.argv[5])

def client(port, *args):
    out = subprocess.run([granq, "--server", "127.0.0.1:" + port, "--json", *args],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out)

def spec(name, steps, every):
    path = os.path.join(work, name + ".json")
    with open(path, "w") as f:
        json.dump({"name": name, "particles": 400, "packingFraction": 0.1, "charge": 0.5,
                   "restitution": 0.9, "seed": 5, "stop": {"steps": steps},
                   "output": {"telemetryEvery": every, "checkpointEvery": 1000}}, f)
    return path

short = spec("short", 2000, 50)
results = {"slurm": ([], []), "local": ([], [])}
for k in range(runs):
    for label, port in (("slurm", slurm_port), ("local", local_port)):
        t0 = time.monotonic()
        run = client(port, "submit", short)["id"]
        running = None
        while True:
            state = client(port, "show", run).get("state")
            now = time.monotonic()
            if running is None and state in ("RUNNING", "SUCCEEDED"):
                running = now - t0
            if state == "SUCCEEDED":
                break
            if state in ("FAILED", "CANCELLED"):
                sys.exit(f"run {run} on {label}: {state}")
            time.sleep(0.02)
        results[label][0].append(running)
        results[label][1].append(now - t0)

ms = lambda xs: 1000 * statistics.median(xs)
for label in ("slurm", "local"):
    to_running, to_done = results[label]
    print(f"{label:5}: submit to RUNNING {ms(to_running):7.0f} ms, submit to SUCCEEDED "
          f"{ms(to_done):7.0f} ms (medians of {runs})")
print(f"overhead per run (Slurm - local, medians): "
      f"{ms(results['slurm'][1]) - ms(results['local'][1]):.0f} ms")

# The telemetry delay: a slow run, its journal polled, its stream followed.
slow = spec("slow", 60000, 500)
run = client(slurm_port, "submit", slow)["id"]
journal = os.path.join(work, "shared", "runs", run, "attempt-0", "journal.bin")
written = {}
def follow_journal():
    offset, count = 0, 0
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        try:
            with open(journal, "rb") as f:
                f.seek(offset)
                data = f.read()
        except FileNotFoundError:
            time.sleep(0.002)
            continue
        now = time.monotonic()
        pos = 0
        while pos + 8 <= len(data):
            n = struct.unpack_from("<I", data, pos)[0]
            if pos + 8 + n > len(data):
                break
            payload = data[pos + 8:pos + 8 + n]
            if payload[:1] == b"\x12":  # JournalRecord.telemetry (field 2)
                written[count] = now
                count += 1
            if payload[:1] == b"\x3a":  # JournalRecord.end (field 7)
                return
            pos += 8 + n
        offset += pos
        time.sleep(0.002)
reader = threading.Thread(target=follow_journal)
reader.start()
received = {}
watch = subprocess.Popen([granq, "--server", "127.0.0.1:" + slurm_port, "--json", "watch", run],
                         stdout=subprocess.PIPE, text=True)
for line in watch.stdout:
    line = line.strip()
    if line.startswith("{") and '"seq"' in line:
        received[int(json.loads(line)["seq"])] = time.monotonic()
watch.wait()
reader.join()
delays = [received[s] - written[s] for s in written if s in received]
if not delays:
    sys.exit("no sample was seen in both the journal and the stream")
print(f"telemetry delay, journal to subscriber: median {ms(delays):.0f} ms, "
      f"max {1000 * max(delays):.0f} ms over {len(delays)} samples")
EOF
