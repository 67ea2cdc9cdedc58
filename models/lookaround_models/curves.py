"""Training curves as people read them: a CSV row per logged step, and the same numbers as TensorBoard
scalars (``tensorboard --logdir OUT/tb``), for the detector's training and fine-tune. PPO's curves go to
both through stable-baselines3's own logger (``lookaround-train``: ``OUT/`` holds its event files)."""

from __future__ import annotations

import csv
import numbers
from pathlib import Path
from typing import ClassVar


def append_csv(path: Path, row: dict) -> None:
    """One row of ``path``, its header written with the first."""
    new = not path.exists()
    with open(path, "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(row))
        if new:
            w.writeheader()
        w.writerow(row)


class Curves:
    """``OUT/<name>.csv`` rows and ``<name>/<column>`` scalars in ``OUT/tb`` at the row's ``step``."""

    _open: ClassVar[dict[Path, Curves]] = {}

    def __init__(self, out: Path):
        self.out = out
        self._writer = None

    @classmethod
    def at(cls, out: Path) -> Curves:
        """The curves of ``out``, one event file per run (opened at its first row)."""
        key = Path(out).resolve()
        if key not in cls._open:
            cls._open[key] = cls(Path(out))
        return cls._open[key]

    def append(self, name: str, row: dict) -> None:
        append_csv(self.out / f"{name}.csv", row)
        if self._writer is None:
            from torch.utils.tensorboard import SummaryWriter

            self._writer = SummaryWriter(log_dir=str(self.out / "tb"))
        step = int(row["step"])
        for key, value in row.items():
            if key != "step" and isinstance(value, numbers.Real) and not isinstance(value, bool):
                self._writer.add_scalar(f"{name}/{key}", float(value), step)
        self._writer.flush()

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def scalars_of(logdir: Path) -> dict[str, list[tuple[int, float]]]:
    """Every scalar TensorBoard would plot from the event files under ``logdir``: tag -> [(step, value)]."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out: dict[str, list[tuple[int, float]]] = {}
    for events in sorted(Path(logdir).rglob("events.out.tfevents.*")):
        acc = EventAccumulator(str(events))
        acc.Reload()
        for tag in acc.Tags()["scalars"]:
            out.setdefault(tag, []).extend((e.step, e.value) for e in acc.Scalars(tag))
    return out
