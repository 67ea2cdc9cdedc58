"""Export a policy network to the ONNX file the daemon's ``onnx`` policy loads.

    python -m lookaround_models.export_policy --out models/policies/untrained.onnx --seed 0

Without ``--checkpoint`` the network is untrained (seeded initial weights): it exercises the daemon's ONNX
path end to end until trained policies exist.
"""

import argparse
from pathlib import Path

import torch

from lookaround_models.policy_net import PolicyNet, PolicyNetConfig

INPUT_NAMES = ["maps", "orientation_bin"]
OUTPUT_NAMES = ["goal", "value", "goal_logit_std"]


def export(net: PolicyNet, out: Path) -> None:
    """Writes ``net`` as ONNX (opset 18, batch of 1, fixed shapes, weights inline)."""
    net.eval()
    k = net.config.map_size
    maps = torch.zeros(1, 2, k, k)
    orientation_bin = torch.zeros(1, dtype=torch.int64)
    out.parent.mkdir(parents=True, exist_ok=True)
    with torch.no_grad():
        torch.onnx.export(
            net,
            (maps, orientation_bin),
            str(out),
            input_names=INPUT_NAMES,
            output_names=OUTPUT_NAMES,
            opset_version=18,
            dynamo=True,
            external_data=False,
            verbose=False,
        )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, required=True, help="ONNX file to write")
    parser.add_argument("--seed", type=int, default=0, help="seed of the initial weights")
    parser.add_argument("--map-size", type=int, default=128, help="K, the side of the map inputs")
    parser.add_argument("--checkpoint", type=Path, help="a state_dict saved by training; untrained if absent")
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    net = PolicyNet(PolicyNetConfig(map_size=args.map_size))
    if args.checkpoint:
        net.load_state_dict(torch.load(args.checkpoint, map_location="cpu"))
    export(net, args.out)
    print(f"wrote {args.out} ({args.out.stat().st_size} bytes, K = {args.map_size})")


if __name__ == "__main__":
    main()
