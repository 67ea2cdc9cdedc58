"""The policy network's peer: onnxruntime running the same exported model on the inputs of the Rust
benchmark (`cargo bench --workspace --bench inference`, runtime/policy/benches/inference.rs: H = (i % 97) /
97, M = 1 where i % 5 < 2, yaw 1.0 rad), one thread, so the two figures can be read side by side. Run both
in the same session, one after the other:

    cargo bench --workspace --bench inference -- --warm-up-time 1 --measurement-time 3
    .venv/bin/python tools/bench/policy_peer.py [models/policies/untrained.onnx]

Prints the median and the 10th percentile over 2,000 runs after 200 warm-up runs, and the goal.
"""

import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import onnxruntime

K = 128
ORIENTATION_BINS = 72


def main() -> int:
    model = Path(sys.argv[1] if len(sys.argv) > 1 else "models/policies/untrained.onnx")
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    session = onnxruntime.InferenceSession(str(model), options, providers=["CPUExecutionProvider"])
    i = np.arange(K * K)
    maps = np.stack([(i % 97) / 97.0, (i % 5 < 2).astype(np.float64)]).astype(np.float32).reshape(1, 2, K, K)
    yaw = 1.0
    bin_ = math.floor((yaw % (2 * math.pi)) / (2 * math.pi) * ORIENTATION_BINS)
    feeds = {"maps": maps, "orientation_bin": np.array([bin_], dtype=np.int64)}
    for _ in range(200):
        session.run(None, feeds)
    times = []
    for _ in range(2000):
        start = time.perf_counter()
        goal = session.run(["goal"], feeds)[0]
        times.append(time.perf_counter() - start)
    times.sort()
    print(
        f"onnxruntime {onnxruntime.__version__}, one thread, {model} at K = {K}: median "
        f"{statistics.median(times) * 1e3:.3f} ms, p10 {times[len(times) // 10] * 1e3:.3f} ms; "
        f"goal {goal[0, 0]:.6f} {goal[0, 1]:.6f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
