"""How the fine-tune's loss terms pull on the network: the supplement's rule for choosing alpha.

    python -m lookaround_models.detector.gradients --labels out/compare/frontier/reconciled --batches 6
    python -m lookaround_models.detector.gradients --labels ... --distil-over foreground --triplet-on rois

The supplement sets the distillation's weight "by empirically comparing the gradients of the two losses",
so that ``L_distil`` does "not dominate over cross-entropy". This measures it: for the first ``--batches``
batches of the fine-tune's first epoch (its own batching, no step taken), the gradient norm of ``L_cls``, of
``alpha * L_distil`` and of ``w_im * L_im`` on the class head (``cls_score``), on the box head and on every
parameter, as ``lookaround-finetune --method ours`` with the same flags computes them at those batches
(without its random flips; ``--method`` is ignored); printed as a Markdown table of medians over the
batches, with each term's ratio to ``L_cls``.
"""

from dataclasses import dataclass, fields
from pathlib import Path

import torch
from torch import nn

from lookaround_models.cli import dataclass_parser
from lookaround_models.detector import finetune
from lookaround_models.detector.model import load_weights


@dataclass
class Args(finetune.Args):
    """``lookaround-finetune``'s arguments (those that shape the losses matter) and how many batches."""

    batches: int = 6
    """Batches of the first epoch to measure."""


def _norm(loss: torch.Tensor, params: list[torch.Tensor]) -> float:
    grads = torch.autograd.grad(loss, params, retain_graph=True, allow_unused=True)
    return float(torch.sqrt(sum(((g**2).sum() for g in grads if g is not None), torch.zeros(()))))


def measure(args: Args) -> dict[str, dict[str, list[float]]]:
    """Per term (``cls``, ``distil``, ``im``) and parameter group (``class head``, ``box head``, ``all``), the
    weighted term's gradient norm at each measured batch."""
    finetune.check(args)
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    model, config, _ = load_weights(Path(args.weights))
    model.train()
    if not args.train_backbone:
        model.backbone.eval()  # frozen, as the fine-tune runs it: its norm layers too
    dataset = finetune.PseudoLabels(
        Path(args.labels), args.seed if args.shuffle_labels else None, args.min_support, args.class_from
    )
    projector = nn.Linear(config.box_head_dim, args.projector_dim) if args.triplet_weight > 0 else None
    named = dict(model.named_parameters())
    groups = {
        "class head": [p for n, p in named.items() if n.startswith("roi_heads.box_predictor.cls_score")],
        "box head": [p for n, p in named.items() if n.startswith("roi_heads.box_head")],
        "all": list(named.values()),
    }
    out: dict[str, dict[str, list[float]]] = {}
    for batch in finetune.session_batches(dataset, args.batch_size, args.seed, 0)[: args.batches]:
        images, targets = finetune.load_batch(dataset, batch, [False] * len(batch))
        losses = finetune.detection_losses(model, projector, images, targets, args)
        terms = {"cls": losses["loss_classifier"], "distil": args.alpha * losses["loss_distil"]}
        if projector is not None:
            terms["im"] = args.triplet_weight * losses["loss_im"]
        for term, loss in terms.items():
            for group, params in groups.items():
                out.setdefault(term, {}).setdefault(group, []).append(_norm(loss, params))
    return out


def markdown(norms: dict[str, dict[str, list[float]]]) -> str:
    groups = list(norms["cls"])
    rows = ["| term | " + " | ".join(f"{g}: norm (÷ L_cls)" for g in groups) + " |"]
    rows.append("|---|" + "---:|" * len(groups))
    for term, by_group in norms.items():
        cells = []
        for g in groups:
            ratio = torch.tensor(by_group[g]) / torch.tensor(norms["cls"][g])
            cells.append(f"{torch.tensor(by_group[g]).median():.3f} ({ratio.median():.2f})")
        rows.append(f"| {term} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> None:
    parsed = vars(dataclass_parser(Args, __doc__).parse_args(argv))
    args = Args(**{f.name: parsed[f.name] for f in fields(Args)})
    print(markdown(measure(args)))


if __name__ == "__main__":
    main()
