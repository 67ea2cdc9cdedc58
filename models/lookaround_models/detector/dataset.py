"""Detector datasets from the simulator: what an exploring robot sees, with COCO ground truth.

    python -m lookaround_models.detector.dataset --split train --domain A --homes 30 --out-dir out/det-data
    lookaround-detector-dataset --split test --domain B --homes 10

One *home* is one scene seed of a split (``config/lookaround.toml``: train 0.., val 1000000.., test
1100000..; home ``i`` of a split is seed ``base + first_home + i``). For each home the real programs run
as on a robot: ``lookaround run`` (the daemon, frontier exploration: it plans goals on the map it builds)
and ``lookaround sim --walk goals`` (the simulated robot follows those goals and publishes RGB-D, odometry
and its synthetic detections, which the daemon's map needs) talk over a private loopback multicast group;
this process subscribes to the RGB-D channel with the real ``lcm`` and lcm-gen types and keeps every
``frame_stride``-th frame; ``--truth-dir`` gives per frame the instance ids and what is in view.

The appearance domain is a simulator config (``models/detector_a.toml``, ``models/detector_b.toml``: the
camera at 320x240 and the ``[sim.scene.appearance]`` domain). Everything goes under
``OUT_DIR/<split>-<domain>/``: ``images/<seed>/<sequence>.png`` and ``annotations.json`` (COCO: RLE masks
of the visible pixels, visible boxes, categories = the map's class ids 0..5, extra fields per image: scene
seed, domain, sequence, true pose; per annotation: instance id, visible and unoccluded pixels,
truncation, distance). An object whose visible pixels are below ``min_visible_px`` (at 640x480, scaled
with the image area) or whose projected box is more than ``max_truncation`` outside the image is kept
with ``iscrowd: 1, ignore: 1`` (the COCO evaluator neither rewards nor penalises detections of it;
training skips it).
Homes already recorded (``homes/<seed>.json``) are not recorded again, so an interrupted build resumes.

Determinism: the scenes, their appearance and the start pose follow from the seed; the trajectory follows
the frontier policy, whose goals reach the simulator over the network, so a goal arriving a step later
on a loaded machine changes the path. The poses actually taken are in ``annotations.json``.
"""

import json
import os
import signal
import subprocess
import sys
import threading
import time
import tomllib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import lookaround_lcm_types as lcm_types
import numpy as np
from faster_coco_eval.core import mask as mask_util
from PIL import Image

from lookaround_models.cli import dataclass_parser
from lookaround_models.detector.classes import CLASS_NAMES, categories
from lookaround_models.gym_env import find_binary

MODELS_DIR = Path(__file__).resolve().parents[2]
DOMAIN_CONFIGS = {"A": MODELS_DIR / "detector_a.toml", "B": MODELS_DIR / "detector_b.toml"}
#: First scene seed of each split (config/lookaround.toml, ``[sim] scene_seed``).
SPLIT_BASE = {"train": 0, "val": 1_000_000, "test": 1_100_000}
#: Image size at which ``min_visible_px`` is stated (the simulator detector's convention).
REFERENCE_PIXELS = 640 * 480


@dataclass
class Args:
    """Arguments of one dataset build (every field is a ``--flag``)."""

    split: str = "train"
    """Which homes: train, val or test (scene-seed ranges of config/lookaround.toml)."""
    domain: str = "A"
    """Appearance domain: A (models/detector_a.toml, pretraining) or B (models/detector_b.toml)."""
    homes: int = 30
    """Number of homes (scene seeds) of the split."""
    first_home: int = 0
    """Index of the first home in the split (home i is seed SPLIT_BASE + first_home + i)."""
    steps: int = 300
    """Simulator steps per home (paper: an episode is 300)."""
    frame_stride: int = 3
    """Keep every n-th frame (consecutive frames are 0.25 m or 10 degrees apart)."""
    rate_hz: float = 10.0
    """Simulator steps per second of wall time (the daemon must answer between steps)."""
    jobs: int = 2
    """Homes recorded at once (each is a daemon and a simulator on its own multicast port)."""
    port_base: int = 7960
    """First UDP port of the private loopback groups (job j uses port_base + j)."""
    min_visible_px: int = 150
    """Objects with fewer visible pixels (at 640x480, scaled with image area) are marked ignore."""
    max_truncation: float = 0.7
    """Objects whose projected box is more than this share outside the image are marked ignore."""
    out_dir: str = "out/det-data"
    """Root of the datasets (git-ignored); the build goes to OUT_DIR/<split>-<domain>/."""


def dataset_dir(out_dir: str | Path, split: str, domain: str) -> Path:
    return Path(out_dir) / f"{split}-{domain}"


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def write_toml(table: dict, path: Path) -> None:
    """Writes nested tables of scalars and lists (all our configs need) as TOML."""
    lines: list[str] = []

    def emit(prefix: str, t: dict) -> None:
        scalars = {k: v for k, v in t.items() if not isinstance(v, dict)}
        if scalars and prefix:
            lines.append(f"[{prefix}]")
        lines.extend(f"{k} = {_toml_value(v)}" for k, v in scalars.items())
        for k, v in t.items():
            if isinstance(v, dict):
                emit(f"{prefix}.{k}" if prefix else k, v)

    emit("", table)
    path.write_text("\n".join(lines) + "\n")


def sim_config(domain: str, url: str) -> dict:
    """The domain's simulator config with ``[lcm] url`` set."""
    if domain not in DOMAIN_CONFIGS:
        raise ValueError(f"--domain {domain!r}: expected one of {sorted(DOMAIN_CONFIGS)}")
    config = tomllib.loads(DOMAIN_CONFIGS[domain].read_text())
    config["lcm"] = {"url": url}
    return config


class FrameTap:
    """Subscribes to the RGB-D channel and writes every ``stride``-th frame's colour as PNG."""

    def __init__(self, url: str, channel: str, images_dir: Path, stride: int):
        import lcm

        self.types = lcm_types.load()
        self.lc = lcm.LCM(url)
        self.images_dir = images_dir
        self.stride = stride
        self.saved: dict[int, str] = {}
        self.received = 0
        self.bad = 0
        self._stop = threading.Event()
        self.lc.subscribe(channel, self._on_frame)
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _on_frame(self, _channel: str, data: bytes) -> None:
        self.received += 1
        try:
            msg = self.types.rgbd_frame_t.decode(data)
            rgb = np.frombuffer(msg.color_rgb8, np.uint8).reshape(msg.height, msg.width, 3)
        except Exception as e:  # lcm-gen decode raises ValueError or struct.error; reshape ValueError
            self.bad += 1
            print(f"dataset: bad RGB-D frame ({e})", file=sys.stderr)
            return
        if msg.sequence % self.stride:
            return
        name = f"{msg.sequence:06d}.png"
        Image.fromarray(rgb).save(self.images_dir / name)
        self.saved[msg.sequence] = name

    def _loop(self) -> None:
        while not self._stop.is_set():
            self.lc.handle_timeout(50)

    def close(self) -> None:
        self._stop.set()
        self._thread.join()


def _wait_for_status(url: str, channel: str, timeout_s: float, daemon: subprocess.Popen) -> None:
    import lcm

    got = threading.Event()
    lc = lcm.LCM(url)
    lc.subscribe(channel, lambda *_: got.set())
    deadline = time.monotonic() + timeout_s
    while not got.is_set():
        if daemon.poll() is not None:
            raise RuntimeError(f"lookaround run exited with {daemon.returncode} before its first status")
        if time.monotonic() > deadline:
            raise RuntimeError(f"lookaround run sent no {channel} within {timeout_s} s")
        lc.handle_timeout(100)


def annotate_frame(truth: dict, ids: np.ndarray, args: Args, image_id: int) -> list[dict]:
    """COCO annotations of one frame from the simulator's truth line and instance-id image."""
    h, w = ids.shape
    min_px = args.min_visible_px * (w * h) / REFERENCE_PIXELS
    anns = []
    for inst in truth["instances"]:
        if inst["class_id"] is None:  # a distractor (chair, cabinet, ...) or structure
            continue
        if CLASS_NAMES[inst["class_id"]] != inst["class"]:
            raise ValueError(
                f"class id {inst['class_id']} is {inst['class']!r} in the simulator, "
                f"{CLASS_NAMES[inst['class_id']]!r} in detector/classes.py"
            )
        mask = ids == inst["instance_id"]
        area = int(mask.sum())
        if area == 0:
            continue
        rle = mask_util.encode(np.asfortranarray(mask.astype(np.uint8)))
        rle["counts"] = rle["counts"].decode("ascii")
        u0, v0, u1, v1 = inst["visible_box"]
        ignore = inst["visible_px"] < min_px or inst["truncation"] > args.max_truncation
        anns.append(
            {
                "image_id": image_id,
                "category_id": inst["class_id"],
                "segmentation": rle,
                "area": area,
                "bbox": [u0, v0, u1 - u0 + 1, v1 - v0 + 1],
                # COCO marks a region whose detections count neither way with iscrowd (an "ignore" key
                # alone is overwritten by pycocotools and faster-coco-eval); both are written.
                "iscrowd": int(ignore),
                "ignore": int(ignore),
                "instance_id": inst["instance_id"],
                "visible_px": inst["visible_px"],
                "amodal_px": inst["amodal_px"],
                "truncation": inst["truncation"],
                "distance_m": inst["distance_m"],
            }
        )
    return anns


def record_home(seed: int, job: int, args: Args, root: Path, binary: Path) -> dict:
    """Runs the daemon and the simulator on one home and returns its images and annotations."""
    url = f"udpm://239.255.76.67:{args.port_base + job}?ttl=0&recv_buf_size=16777216"
    work = root / "work" / str(seed)
    truth_dir = work / "truth"
    images_dir = root / "images" / str(seed)
    images_dir.mkdir(parents=True, exist_ok=True)
    work.mkdir(parents=True, exist_ok=True)
    config_path = work / "sim.toml"
    write_toml(sim_config(args.domain, url), config_path)
    tap = FrameTap(url, "LOOKAROUND_RGBD", images_dir, args.frame_stride)
    with open(work / "daemon.log", "w") as dlog:
        daemon = subprocess.Popen(
            [str(binary), "run", "--config", str(config_path), "--policy", "frontier"],
            stdout=dlog,
            stderr=subprocess.STDOUT,
        )
        try:
            _wait_for_status(url, "LOOKAROUND_STATUS", 20.0, daemon)
            subprocess.run(
                [
                    str(binary),
                    "sim",
                    "--config",
                    str(config_path),
                    "--scene-seed",
                    str(seed),
                    "--steps",
                    str(args.steps),
                    "--walk",
                    "goals",
                    "--rate-hz",
                    str(args.rate_hz),
                    "--truth-dir",
                    str(truth_dir),
                ],
                check=True,
                stdout=subprocess.DEVNULL,
                stderr=open(work / "sim.log", "w"),
            )
            time.sleep(0.3)  # the last frames are still in flight
        finally:
            daemon.send_signal(signal.SIGINT)
            try:
                daemon.wait(10)
            except subprocess.TimeoutExpired:
                daemon.kill()
                daemon.wait()
            tap.close()
    images, annotations = [], []
    scene = json.loads((truth_dir / "scene.json").read_text())
    for line in (truth_dir / "truth.jsonl").read_text().splitlines():
        truth = json.loads(line)
        seq = truth["sequence"]
        if seq % args.frame_stride or seq not in tap.saved:
            continue
        ids = np.load(truth_dir / truth["instance_ids"])
        image_id = seed * 10_000 + seq
        images.append(
            {
                "id": image_id,
                "file_name": f"{seed}/{tap.saved[seq]}",
                "width": int(ids.shape[1]),
                "height": int(ids.shape[0]),
                "scene_seed": seed,
                "domain": args.domain,
                "appearance": scene.get("appearance_domain"),
                "sequence": seq,
                "stamp_ns": truth["stamp_ns"],
                "world_pose": truth["world_pose"],
            }
        )
        annotations.extend(annotate_frame(truth, ids, args, image_id))
    kept = len(range(0, args.steps, args.frame_stride))
    home = {
        "scene_seed": seed,
        "frames_received": tap.received,
        "frames_bad": tap.bad,
        "frames_expected": kept,
        "images": images,
        "annotations": annotations,
    }
    for f in truth_dir.glob("instance_ids_*.npy"):
        f.unlink()
    return home


def merge(root: Path, seeds: list[int], args: Args) -> dict:
    """``annotations.json`` of the recorded homes, annotation ids numbered in home order."""
    images, annotations = [], []
    for seed in seeds:
        home = json.loads((root / "homes" / f"{seed}.json").read_text())
        images.extend(home["images"])
        annotations.extend(home["annotations"])
    for i, a in enumerate(annotations, start=1):
        a["id"] = i
    coco = {
        "info": {
            "description": f"lookaround detector dataset {args.split}-{args.domain}",
            "args": asdict(args),
        },
        "images": images,
        "annotations": annotations,
        "categories": categories(),
    }
    (root / "annotations.json").write_text(json.dumps(coco))
    return coco


def build(args: Args) -> Path:
    if args.split not in SPLIT_BASE:
        raise ValueError(f"--split {args.split!r}: expected one of {sorted(SPLIT_BASE)}")
    sim_config(args.domain, "")  # names a bad domain before anything runs
    binary = find_binary()
    root = dataset_dir(args.out_dir, args.split, args.domain)
    (root / "homes").mkdir(parents=True, exist_ok=True)
    seeds = [SPLIT_BASE[args.split] + args.first_home + i for i in range(args.homes)]
    todo = [s for s in seeds if not (root / "homes" / f"{s}.json").exists()]
    print(f"dataset: {root}: {len(seeds)} homes, {len(seeds) - len(todo)} already recorded", flush=True)
    free_jobs = list(range(args.jobs))
    lock = threading.Lock()

    def one(seed: int) -> None:
        with lock:
            job = free_jobs.pop()
        try:
            t0 = time.monotonic()
            home = record_home(seed, job, args, root, binary)
            tmp = root / "homes" / f"{seed}.json.tmp"
            tmp.write_text(json.dumps(home))
            os.replace(tmp, root / "homes" / f"{seed}.json")
            n_ann = sum(1 for a in home["annotations"] if not a["ignore"])
            print(
                f"dataset: home {seed}: {len(home['images'])} images ({home['frames_received']} frames in, "
                f"{home['frames_expected']} expected), {n_ann} objects, {time.monotonic() - t0:.0f} s",
                flush=True,
            )
        finally:
            with lock:
                free_jobs.append(job)

    with ThreadPoolExecutor(args.jobs) as pool:
        for f in [pool.submit(one, s) for s in todo]:
            f.result()
    coco = merge(root, seeds, args)
    counts = [0] * len(CLASS_NAMES)
    for a in coco["annotations"]:
        if not a["ignore"]:
            counts[a["category_id"]] += 1
    per_class = ", ".join(f"{n} {c}" for n, c in zip(CLASS_NAMES, counts, strict=True))
    print(f"dataset: {root / 'annotations.json'}: {len(coco['images'])} images; objects: {per_class}")
    return root


def main(argv: list[str] | None = None) -> None:
    parser = dataclass_parser(Args, __doc__)
    build(Args(**vars(parser.parse_args(argv))))


if __name__ == "__main__":
    main()
