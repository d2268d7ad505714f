#!/usr/bin/python3
"""The Python client's run.telemetry() of a 10,000-sample run against `granq telemetry --csv`
of the same run, measured in the same process on a granqd of its own; prints medians and their
ratio. Name the CPU when quoting the figures.
    PYTHONPATH=build/python tests/benchmarks/python_telemetry.py [BIN_DIR] [REPEATS]
"""
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time

import granq

bin_dir = sys.argv[1] if len(sys.argv) > 1 else "build/bin"
repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 5
with socket.socket() as s:
    s.bind(("127.0.0.1", 0))
    address = f"127.0.0.1:{s.getsockname()[1]}"
with tempfile.TemporaryDirectory(prefix="granq-pybench-") as work:
    daemon = subprocess.Popen([f"{bin_dir}/granqd", "--listen", address, "--data-dir",
                               os.path.join(work, "data")], stderr=subprocess.DEVNULL)
    try:
        client = granq.Client(address)
        for _ in range(300):
            try:
                client.runs()
                break
            except granq.Unavailable:
                time.sleep(0.1)
        run = client.submit({"name": "telemetry-bench", "particles": 100, "packingFraction": 0.1,
                             "seed": 1, "stop": {"steps": 9999},
                             "output": {"telemetryEvery": 1}}).wait()
        assert run.message.telemetry_samples == 10000, run.message.telemetry_samples
        python, cli = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            df = run.telemetry()
            python.append(time.perf_counter() - t0)
            assert len(df) == 10000
            t0 = time.perf_counter()
            subprocess.run([f"{bin_dir}/granq", "--server", address, "telemetry", run.id,
                            "--csv", os.path.join(work, "t.csv")], check=True,
                           capture_output=True)
            cli.append(time.perf_counter() - t0)
        p, c = statistics.median(python), statistics.median(cli)
        with open("/proc/cpuinfo") as f:
            model = next(l.split(":", 1)[1].strip() for l in f if l.startswith("model name"))
        print(f"CPU: {model}, {os.cpu_count()} cores")
        print(f"run.telemetry() of 10000 samples: {1000 * p:.0f} ms; granq telemetry --csv: "
              f"{1000 * c:.0f} ms (medians of {repeats}); ratio {p / c:.2f}")
    finally:
        daemon.terminate()
        daemon.wait()
