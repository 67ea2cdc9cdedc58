"""Decode throughput of lcm_types (Rust) against the lcm-gen Python types, on the same bytes, in one run.

Generates the Python types with the real lcm-gen, runs the Rust `decode_timing` example (which writes the
benchmark messages and times its own decode), then times the Python decode of the same files and prints a
table with the ratio. The Python `lcm` package's C core only moves bytes; message decoding is the generated
Python (struct.unpack over a BytesIO), so that is the peer measured here.

Usage (from anywhere): .venv/bin/python tools/bench/decode_vs_python.py [--reps N]
"""

import argparse
import importlib
import json
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]


def python_ns_per_decode(cls, data, reps):
    for _ in range(max(1, reps // 10)):
        cls.decode(data)
    samples = []
    for _ in range(reps):
        start = time.perf_counter_ns()
        cls.decode(data)
        samples.append(time.perf_counter_ns() - start)
    return statistics.median(samples)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=200, help="timed Python decodes per message")
    args = parser.parse_args()
    lcm_gen = ROOT / ".venv/bin/lcm-gen"
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        for lcm_file in sorted((ROOT / "lcm_types/lcm").glob("*.lcm")):
            subprocess.run(
                [str(lcm_gen), "--python", "--ppath", str(tmp / "py"), str(lcm_file)],
                check=True,
                capture_output=True,
            )
        sys.path.insert(0, str(tmp / "py"))
        rust = subprocess.run(
            [
                "cargo",
                "run",
                "--release",
                "--quiet",
                "-p",
                "lcm_types",
                "--example",
                "decode_timing",
                "--",
                str(tmp / "bytes"),
            ],
            cwd=ROOT,
            check=True,
            capture_output=True,
            text=True,
        )
        print(
            f"{'message':<22} {'bytes':>9} {'rust us':>9} {'python us':>10} {'rust MB/s':>10} "
            f"{'python MB/s':>12} {'python/rust':>12}"
        )
        for line in rust.stdout.splitlines():
            run = json.loads(line)
            package, _, name = run["type"].rpartition(".")
            cls = getattr(importlib.import_module(f"{package}.{name}"), name)
            data = (tmp / "bytes" / f"{run['name']}.bin").read_bytes()
            py_ns = python_ns_per_decode(cls, data, args.reps)
            rust_ns = run["rust_ns_per_decode"]
            mb = run["bytes"] / 1e6
            print(
                f"{run['name']:<22} {run['bytes']:>9} {rust_ns / 1e3:>9.1f} {py_ns / 1e3:>10.1f} "
                f"{mb / (rust_ns / 1e9):>10.0f} {mb / (py_ns / 1e9):>12.0f} {py_ns / rust_ns:>12.1f}"
            )


if __name__ == "__main__":
    main()
