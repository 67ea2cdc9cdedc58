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


WEIGHTS_NOT_EXPORTED = ("critic.bias", "actor_log_std")
"""State-dict entries an export does not carry by name: the critic's bias (folded into a constant) and the
log std (exported as ``goal_logit_std``, its exponential)."""


def load_weights(net: PolicyNet, path: Path) -> None:
    """Loads a ``PolicyNet`` state_dict (``.pt``) or the weights of an exported policy (``.onnx``) into
    ``net``. From ONNX every weight comes by name but ``WEIGHTS_NOT_EXPORTED``: the log std is read back from
    ``goal_logit_std`` and the critic's bias is left as ``net`` has it; a weight missing from the file, or of
    another shape, is an error that names it."""
    path = Path(path)
    if path.suffix != ".onnx":
        net.load_state_dict(torch.load(path, map_location="cpu"))
        return
    import onnx
    from onnx import numpy_helper

    stored = {i.name: numpy_helper.to_array(i) for i in onnx.load(str(path)).graph.initializer}
    state = net.state_dict()
    for name, tensor in state.items():
        if name in WEIGHTS_NOT_EXPORTED:
            continue
        if name not in stored:
            raise ValueError(
                f"{path}: no weight {name!r}: not an export of this network, or an untrained one (the"
                " exporter merges equal constants such as zero biases; start from its .pt)"
            )
        if tuple(stored[name].shape) != tuple(tensor.shape):
            raise ValueError(
                f"{path}: weight {name!r} is {list(stored[name].shape)}, expected {list(tensor.shape)}"
            )
        state[name] = torch.from_numpy(stored[name].copy())
    if "goal_logit_std" in stored:
        state["actor_log_std"] = torch.from_numpy(stored["goal_logit_std"].reshape(2).copy()).log()
    net.load_state_dict(state)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, required=True, help="ONNX file to write")
    parser.add_argument("--seed", type=int, default=0, help="seed of the initial weights")
    parser.add_argument("--map-size", type=int, default=128, help="K, the side of the map inputs")
    parser.add_argument(
        "--checkpoint",
        type=Path,
        help="a state_dict saved by training (or an ONNX export); untrained if absent",
    )
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    net = PolicyNet(PolicyNetConfig(map_size=args.map_size))
    if args.checkpoint:
        load_weights(net, args.checkpoint)
    export(net, args.out)
    print(f"wrote {args.out} ({args.out.stat().st_size} bytes, K = {args.map_size})")


if __name__ == "__main__":
    main()
