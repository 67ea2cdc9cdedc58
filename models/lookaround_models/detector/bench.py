"""Inference and training speed of the detector on this machine (figures for BENCHMARKS, never a test).

    python -m lookaround_models.detector.bench --weights out/det-pretrain/last.pt --images out/det-data/val-A

Times ``detect()`` (transform, network, per-detection softmax, masks pasted at image size) on real dataset
images at 320x240 and at 640x480 (the same images upscaled) with 1 and 2 torch threads, and training
steps of two images; prints one JSON object.
"""

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from lookaround_models.cli import dataclass_parser
from lookaround_models.detector.data import DetectionDataset
from lookaround_models.detector.model import build_detector, count_parameters, detect, load_weights


@dataclass
class Args:
    """Arguments of the benchmark."""

    weights: str = "out/det-pretrain/last.pt"
    """Detector weights (a trained network: an untrained one returns the maximum number of detections)."""
    images: str = "out/det-data/val-A"
    """A dataset directory whose images are timed."""
    frames: int = 20
    """Frames timed per configuration (after 2 warm-up frames)."""
    train_steps: int = 5
    """Training steps of two images timed (after one warm-up step)."""


def main(argv: list[str] | None = None) -> None:
    args = Args(**vars(dataclass_parser(Args, __doc__).parse_args(argv)))
    model, config, meta = load_weights(Path(args.weights))
    ds = DetectionDataset(Path(args.images))
    frames = [torch.from_numpy(ds.image(i).copy()) for i in ds.ids[: args.frames + 2]]
    out: dict = {
        "weights": args.weights,
        "step": meta.get("step"),
        "parameters": count_parameters(model),
        "weights_mb": round(Path(args.weights).stat().st_size / 2**20, 2),
        "inference_ms": {},
    }
    for size in ((240, 320), (480, 640)):
        resized = [F.interpolate(f.permute(2, 0, 1)[None].float(), size=size, mode="bilinear")[0]
                   .round().clamp(0, 255).byte().permute(1, 2, 0) for f in frames]  # fmt: skip
        for threads in (1, 2):
            torch.set_num_threads(threads)
            times = []
            for i, f in enumerate(resized):
                t0 = time.perf_counter()
                detect(model, f)
                if i >= 2:
                    times.append((time.perf_counter() - t0) * 1000)
            key = f"{size[1]}x{size[0]}_threads{threads}"
            out["inference_ms"][key] = {"p50": round(float(np.percentile(times, 50)), 1),
                                        "p99": round(float(np.percentile(times, 99)), 1)}  # fmt: skip
    torch.set_num_threads(1)
    train = build_detector(config)
    train.load_state_dict(model.state_dict())
    train.train()
    opt = torch.optim.SGD(train.parameters(), lr=1e-5)
    batch = [ds[i] for i in range(2)]
    images = [b[0] for b in batch]
    targets = [{k: v for k, v in b[1].items() if k != "image_id"} for b in batch]
    times = []
    for i in range(args.train_steps + 1):
        t0 = time.perf_counter()
        loss = sum(train(images, targets).values())
        opt.zero_grad()
        loss.backward()
        opt.step()
        if i:
            times.append(time.perf_counter() - t0)
    out["train_images_per_s_threads1"] = round(2 / float(np.median(times)), 2)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
