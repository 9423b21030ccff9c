"""Shared helpers of the benchmarks in tests/bench/ (run by `make bench`).

Each bench_*.py prints its records, one JSON object per line, on stdout:
{"name", "value", "unit", "peer", "peer_value", "ratio", "runs"}; `value` and
`peer_value` are medians over `runs` repetitions (the machine is noisy).
scripts/bench collects them into out/bench.json.
"""
import json
import os
import statistics
import subprocess
import sys
import time

BIN = os.environ.get("SADDLE_BIN", "build/bin")
TMP = os.environ.get("SADDLE_TMP", "out/bench-tmp")
SHARED = os.environ.get("SADDLE_SHARED", "../shared")
RUNS = int(os.environ.get("SADDLE_BENCH_RUNS", "5"))


def exe(verb):
    return os.path.join(BIN, "saddle-" + verb)


def median_wall(fn, runs=RUNS):
    """Median wall time in seconds of fn() over runs calls."""
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def run(cmd):
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def median_command(cmd, runs=RUNS):
    return median_wall(lambda: run(cmd), runs)


def record(name, value, unit, peer=None, peer_value=None, runs=RUNS, higher_is_better=False):
    """Print one record. ratio = ours / peer for times, peer / ours inverted
    for throughputs, so a ratio above 1 always means we are ahead."""
    ratio = None
    if peer_value:
        ratio = value / peer_value if higher_is_better else peer_value / value
    rec = {"name": name, "value": value, "unit": unit, "peer": peer,
           "peer_value": peer_value, "ratio": ratio, "runs": runs}
    print(json.dumps(rec), flush=True)
    print(f"{name}: {value:.6g} {unit}" + (f" (peer {peer}: {peer_value:.6g}, ratio {ratio:.3g})" if peer_value else ""),
          file=sys.stderr, flush=True)
