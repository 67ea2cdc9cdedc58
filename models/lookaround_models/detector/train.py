"""Pretrains the off-the-shelf detector on simulator ground truth (domain A), selected on validation.

    nice -n 15 lookaround-train-detector --out-dir out/det-pretrain            # resumes if interrupted
    python -m lookaround_models.detector.train --total-steps 200 --out-dir /tmp/det-smoke

From random weights (nothing downloaded). Everything goes under ``--out-dir``:

    args.json       the arguments of the first start
    progress.csv    per --log-every steps: step, epoch, images, wall_s, images_per_s, lr, loss and every loss
                    term (running means over the last ~50 steps)
    val.csv         per validation: step, box and mask AP50 and AP on --val (at most --val-max-images)
    checkpoint.pt   model, optimiser, step, best score: written every --checkpoint-every-s seconds, on SIGTERM
                    or SIGINT, and at the end; a new start with the same --out-dir resumes from it
    last.pt         the latest weights (``model.load_weights`` format)
    best.pt         the weights with the best validation box AP50 so far (selection on --val only)

Data order and augmentation are a function of (seed, sample index), so a resumed run sees what an
uninterrupted one would. The learning rate is a function of the step (linear warm-up, cosine decay).
"""

import json
import math
import signal
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from lookaround_models.cli import dataclass_parser
from lookaround_models.curves import Curves
from lookaround_models.detector.data import DetectionDataset, hflip
from lookaround_models.detector.evaluate import evaluate_dataset
from lookaround_models.detector.model import DetectorConfig, build_detector, count_parameters, save_weights

LOSS_TERMS = ("loss_objectness", "loss_rpn_box_reg", "loss_classifier", "loss_box_reg", "loss_mask")


@dataclass
class Args:
    """Arguments of one pretraining run (every field is a ``--flag``)."""

    data_dir: str = "out/det-data"
    """Root of the datasets (python -m lookaround_models.detector.dataset)."""
    train: str = "train-A"
    """Training dataset under DATA_DIR."""
    val: str = "val-A"
    """Validation dataset under DATA_DIR: the checkpoint with the best box AP50 on it becomes best.pt."""
    out_dir: str = "out/det-pretrain"
    """Where the run's files go; a run started again with the same directory resumes."""
    seed: int = 0
    """Seed of the initial weights, the data order and the flips."""
    backbone: str = "mobilenet_v3_small"
    """mobilenet_v3_small or mobilenet_v3_large (model.DetectorConfig)."""
    norm: str = "group"
    """Normalisation layers: group or batch (model.DetectorConfig)."""
    total_steps: int = 6000
    """Optimiser steps; the learning-rate schedule spans them."""
    batch_size: int = 2
    """Images per step."""
    lr: float = 1e-3
    """Peak learning rate of AdamW."""
    weight_decay: float = 1e-4
    """AdamW's weight decay."""
    warmup_steps: int = 200
    """Linear warm-up from lr / 100."""
    min_lr_ratio: float = 0.05
    """The cosine decay ends at lr * this."""
    grad_clip: float = 10.0
    """Gradient-norm clip."""
    flip: bool = True
    """Mirror each training image left to right with probability 0.5."""
    max_train_images: int = 0
    """Use only the first n training images (0 = all)."""
    threads: int = 1
    """torch threads."""
    log_every: int = 20
    """Steps between progress lines and progress.csv rows."""
    checkpoint_every_s: float = 300.0
    """Seconds of wall time between checkpoints."""
    val_every: int = 1000
    """Steps between validations (and at the end)."""
    val_max_images: int = 150
    """Validate on at most this many images of --val (a fixed seeded draw; 0 = all)."""
    max_wall_s: float = 0.0
    """Stop cleanly (checkpoint, exit 0) after this much wall time in this process; 0 = no limit."""


def learning_rate(args: Args, step: int) -> float:
    if step < args.warmup_steps:
        return args.lr * (0.01 + 0.99 * step / max(args.warmup_steps, 1))
    t = min(1.0, (step - args.warmup_steps) / max(args.total_steps - args.warmup_steps, 1))
    return args.lr * (args.min_lr_ratio + (1 - args.min_lr_ratio) * 0.5 * (1 + math.cos(math.pi * t)))


def sample(dataset: DetectionDataset, args: Args, index: int):
    """The ``index``-th training sample of the run: epoch ``index // n`` in a seeded order, seeded flip."""
    n = len(dataset)
    epoch, pos = divmod(index, n)
    order = torch.randperm(n, generator=torch.Generator().manual_seed(args.seed * 100_003 + epoch))
    image, target = dataset[int(order[pos])]
    flip_draw = torch.rand((), generator=torch.Generator().manual_seed(args.seed * 1_000_003 + index))
    if args.flip and flip_draw < 0.5:
        image, target = hflip(image, target)
    return image, target


def _save_checkpoint(path: Path, model, opt, step: int, best: float, args: Args) -> None:
    tmp = path.with_suffix(".tmp")
    torch.save(
        {
            "model": model.state_dict(),
            "optimizer": opt.state_dict(),
            "step": step,
            "best": best,
            "args": asdict(args),
        },
        tmp,
    )
    tmp.replace(path)


def validate(model, args: Args, step: int, out: Path, config: DetectorConfig, best: float) -> float:
    model.eval()
    t0 = time.monotonic()
    metrics, _, _ = evaluate_dataset(model, Path(args.data_dir) / args.val, args.val_max_images, seed=0)
    model.train()
    row = {
        "step": step,
        "box_ap50": metrics["box"]["ap50"],
        "box_ap": metrics["box"]["ap"],
        "mask_ap50": metrics["mask"]["ap50"],
        "mask_ap": metrics["mask"]["ap"],
        "images": metrics["images"],
        "wall_s": round(time.monotonic() - t0, 1),
    }
    Curves.at(out).append("val", row)
    print(
        f"val {args.val} at step {step}: box AP50 {100 * row['box_ap50']:.1f}, mask AP50 "
        f"{100 * row['mask_ap50']:.1f} ({row['images']} images, {row['wall_s']} s)",
        flush=True,
    )
    if row["box_ap50"] > best:
        best = row["box_ap50"]
        save_weights(
            out / "best.pt",
            model,
            config,
            {"step": step, "val": args.val, "val_metrics": metrics, "train": args.train, "seed": args.seed},
        )
    return best


def train(args: Args) -> Path:
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    config = DetectorConfig(backbone=args.backbone, norm=args.norm)
    model = build_detector(config)
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=args.weight_decay)
    step, best = 0, -1.0
    ckpt_path = out / "checkpoint.pt"
    if ckpt_path.exists():
        ckpt = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        saved = Args(**ckpt["args"])
        for f in ("backbone", "norm", "seed", "train", "batch_size"):
            if getattr(saved, f) != getattr(args, f):
                raise SystemExit(
                    f"{ckpt_path}: --{f.replace('_', '-')} was {getattr(saved, f)!r}, "
                    f"now {getattr(args, f)!r}"
                )
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        step, best = ckpt["step"], ckpt["best"]
        print(f"resuming {out} at step {step} (best val box AP50 {100 * max(best, 0):.1f})", flush=True)
    else:
        (out / "args.json").write_text(json.dumps(asdict(args), indent=1))
    dataset = DetectionDataset(Path(args.data_dir) / args.train)
    if args.max_train_images:
        dataset.ids = dataset.ids[: args.max_train_images]
    print(
        f"train {args.train}: {len(dataset)} images; model {count_parameters(model) / 1e6:.2f} M parameters; "
        f"{config.backbone}, {config.norm} norm; {args.total_steps} steps of {args.batch_size}",
        flush=True,
    )

    stop = {"signal": None}

    def on_signal(signum, _frame):
        stop["signal"] = signum

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    model.train()
    running = {k: 0.0 for k in ("loss", *LOSS_TERMS)}
    weight = 0.0
    started = last_ckpt = last_log = time.monotonic()
    images_since_log = 0
    skipped = 0
    while step < args.total_steps and stop["signal"] is None:
        lr = learning_rate(args, step)
        for g in opt.param_groups:
            g["lr"] = lr
        batch = [sample(dataset, args, step * args.batch_size + j) for j in range(args.batch_size)]
        images = [b[0] for b in batch]
        targets = [{k: v for k, v in b[1].items() if k != "image_id"} for b in batch]
        losses = model(images, targets)
        loss = sum(losses.values())
        if not torch.isfinite(loss):
            skipped += 1
            print(
                f"step {step}: loss {loss.item()} not finite, step skipped ({skipped} so far)",
                file=sys.stderr,
            )
            opt.zero_grad(set_to_none=True)
            step += 1
            continue
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), args.grad_clip)
        opt.step()
        step += 1
        images_since_log += len(images)
        weight = 0.98 * weight + 0.02
        for k in running:
            v = loss.item() if k == "loss" else losses[k].item()
            running[k] = 0.98 * running[k] + 0.02 * v
        if step % args.log_every == 0 or step == args.total_steps:
            now = time.monotonic()
            row = {
                "step": step,
                "epoch": round(step * args.batch_size / len(dataset), 3),
                "images": step * args.batch_size,
                "wall_s": round(now - started, 1),
                "images_per_s": round(images_since_log / max(now - last_log, 1e-9), 3),
                "lr": lr,
                **{k: round(v / weight, 5) for k, v in running.items()},
            }
            Curves.at(out).append("progress", row)
            print(
                f"step {step}/{args.total_steps} epoch {row['epoch']:.2f} {row['images_per_s']:.2f} img/s "
                f"lr {lr:.2e} "
                f"loss {row['loss']:.3f} (" + " ".join(f"{k[5:]} {row[k]:.3f}" for k in LOSS_TERMS) + ")",
                flush=True,
            )
            last_log, images_since_log = now, 0
        if step % args.val_every == 0 or step == args.total_steps:
            best = validate(model, args, step, out, config, best)
        if time.monotonic() - last_ckpt > args.checkpoint_every_s:
            _save_checkpoint(ckpt_path, model, opt, step, best, args)
            save_weights(
                out / "last.pt", model, config, {"step": step, "train": args.train, "seed": args.seed}
            )
            last_ckpt = time.monotonic()
        if args.max_wall_s and time.monotonic() - started > args.max_wall_s:
            print(f"--max-wall-s {args.max_wall_s} reached at step {step}", flush=True)
            break
    _save_checkpoint(ckpt_path, model, opt, step, best, args)
    save_weights(out / "last.pt", model, config, {"step": step, "train": args.train, "seed": args.seed})
    why = f"signal {stop['signal']}" if stop["signal"] else f"step {step}"
    print(f"stopped at {why}; checkpoint {ckpt_path}", flush=True)
    return out


def main(argv: list[str] | None = None) -> None:
    args = Args(**vars(dataclass_parser(Args, __doc__).parse_args(argv)))
    train(args)


if __name__ == "__main__":
    main()
