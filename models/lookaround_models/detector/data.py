"""Reading a detector dataset (``dataset.py``'s COCO files) as torchvision detection targets."""

import json
from pathlib import Path

import numpy as np
import torch
from faster_coco_eval.core import mask as mask_util
from PIL import Image

from lookaround_models.detector.model import to_torchvision_labels


def load_coco(root: Path) -> dict:
    path = Path(root) / "annotations.json"
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: no such dataset (build it with python -m lookaround_models.detector.dataset)"
        )
    return json.loads(path.read_text())


class DetectionDataset(torch.utils.data.Dataset):
    """Images of one dataset directory with their torchvision targets (``boxes`` xyxy px, ``labels`` 1..6,
    ``masks`` [N, H, W] uint8); objects marked ignore are left out."""

    def __init__(self, root: Path, image_ids: list[int] | None = None):
        self.root = Path(root)
        coco = load_coco(self.root)
        images = {im["id"]: im for im in coco["images"]}
        self.ids = list(images) if image_ids is None else list(image_ids)
        self.images = images
        self.anns: dict[int, list[dict]] = {i: [] for i in self.ids}
        for a in coco["annotations"]:
            if a["image_id"] in self.anns and not a.get("iscrowd", 0):
                self.anns[a["image_id"]].append(a)

    def __len__(self) -> int:
        return len(self.ids)

    def image(self, image_id: int) -> np.ndarray:
        """uint8 [H, W, 3]."""
        return np.asarray(
            Image.open(self.root / "images" / self.images[image_id]["file_name"]).convert("RGB")
        )

    def __getitem__(self, index: int):
        image_id = self.ids[index]
        rgb = torch.from_numpy(self.image(image_id).copy())
        anns = self.anns[image_id]
        h, w = rgb.shape[:2]
        if anns:
            masks = torch.from_numpy(np.stack([mask_util.decode(a["segmentation"]) for a in anns]))
            boxes = torch.tensor(
                [[x, y, x + bw, y + bh] for x, y, bw, bh in (a["bbox"] for a in anns)], dtype=torch.float32
            )
            labels = to_torchvision_labels(torch.tensor([a["category_id"] for a in anns]))
        else:
            masks = torch.zeros((0, h, w), dtype=torch.uint8)
            boxes = torch.zeros((0, 4), dtype=torch.float32)
            labels = torch.zeros((0,), dtype=torch.int64)
        image = rgb.permute(2, 0, 1).float().div(255.0)
        return image, {"boxes": boxes, "labels": labels, "masks": masks, "image_id": image_id}


def hflip(image: torch.Tensor, target: dict) -> tuple[torch.Tensor, dict]:
    """The image [3, H, W] and its target mirrored left to right."""
    w = image.shape[-1]
    b = target["boxes"]
    boxes = torch.stack([w - b[:, 2], b[:, 1], w - b[:, 0], b[:, 3]], dim=1)
    return image.flip(-1), {**target, "boxes": boxes, "masks": target["masks"].flip(-1)}
