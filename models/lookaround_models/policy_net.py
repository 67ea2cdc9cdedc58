"""The exploration policy network of Look Around (paper, supplementary "Implementation details on pi").

Input: a 2 x K x K map stack (channel 0: the disagreement map H, channel 1: the explored map M with the agent
drawn in, both in [0, 1]) and the agent's orientation as one of ``ORIENTATION_BINS`` bins of 5 degrees.
Five 3x3 convolutions with max-pooling encode the maps; the orientation goes through an embedding and is
concatenated; two linear layers of 256 follow. The actor is a Gaussian over the goal's pre-squash (x, y);
the goal is ``sigmoid`` of it, in [0, 1]^2 of the policy window. The critic is a linear value head.

The Gaussian's mean is bounded, ``mean_bound * tanh(raw / mean_bound)``, and its standard deviation is a
learned, state-independent parameter (both in logit space). The paper says neither; unbounded, the mean
drifted past the sigmoid's knee into a corner of the window, where every sample is the same goal and nothing
pulls it back (measured on the first trained policies, ``models/README.md``).

The ONNX export (``export_policy.py``) is the actor's mean goal ``sigmoid(mean)``, the value and the
Gaussian's spread. Its interface is what the daemon's ``onnx`` policy checks at load time:

    inputs:  maps            float32 [1, 2, K, K]
             orientation_bin int64   [1]
    outputs: goal            float32 [1, 2]   (x, y) in [0, 1]^2 of the window, x along columns
             value           float32 [1, 1]
             goal_logit_std  float32 [1, 2]   the std in logit space the daemon draws goals with
"""

from dataclasses import dataclass

import torch
from torch import nn

ORIENTATION_BINS = 72
"""Orientation bins of 5 degrees each: bin = floor((yaw mod 2 pi) / (2 pi / 72))."""


@dataclass(frozen=True)
class PolicyNetConfig:
    """Shape of the network."""

    map_size: int = 128
    """K: side of the square map inputs (paper: 128). Must be divisible by 16."""
    orientation_embedding: int = 8
    """Width of the orientation embedding."""
    hidden: int = 256
    """Width of the two linear layers (paper: 256)."""
    mean_bound: float = 3.0
    """Bound of the Gaussian's mean in logit space (``mean_bound * tanh(raw / mean_bound)``); above 0."""
    log_std_init: float = 0.0
    """Initial log standard deviation of the Gaussian in logit space (learned, state-independent)."""


class PolicyNet(nn.Module):
    """Actor-critic over the [H, M] map stack and the orientation bin."""

    def __init__(self, config: PolicyNetConfig = PolicyNetConfig()):
        super().__init__()
        if config.map_size % 16:
            raise ValueError(f"map_size must be divisible by 16, got {config.map_size}")
        if not config.mean_bound > 0:
            raise ValueError(f"mean_bound must be above 0, got {config.mean_bound}")
        self.config = config
        # Five 3x3 convolutions; four max-pools bring K down to K/16.
        self.encoder = nn.Sequential(
            nn.MaxPool2d(2),
            nn.Conv2d(2, 32, 3, padding=1),
            nn.ReLU(),
            nn.MaxPool2d(2),
            nn.Conv2d(32, 64, 3, padding=1),
            nn.ReLU(),
            nn.MaxPool2d(2),
            nn.Conv2d(64, 128, 3, padding=1),
            nn.ReLU(),
            nn.MaxPool2d(2),
            nn.Conv2d(128, 64, 3, padding=1),
            nn.ReLU(),
            nn.Conv2d(64, 32, 3, padding=1),
            nn.ReLU(),
        )
        side = config.map_size // 16
        self.orientation = nn.Embedding(ORIENTATION_BINS, config.orientation_embedding)
        self.trunk = nn.Sequential(
            nn.Linear(32 * side * side + config.orientation_embedding, config.hidden),
            nn.ReLU(),
            nn.Linear(config.hidden, config.hidden),
            nn.ReLU(),
        )
        self.actor_mean = nn.Linear(config.hidden, 2)
        self.actor_log_std = nn.Parameter(torch.full((2,), config.log_std_init))
        self.critic = nn.Linear(config.hidden, 1)
        self._init_weights()

    def _init_weights(self) -> None:
        """Orthogonal weights and zero biases, gain sqrt(2) before ReLUs, 1 for the critic and 0.01 for the
        goal's mean (the PPO implementations' initialisation: cleanrl's ``layer_init``, SB3's ``ortho_init``,
        which SB3 does not apply to a network built in ``_build``). The untrained policy is then the Gaussian
        centred on the window's middle: with the window following the agent, goals around the robot."""
        for module in [*self.encoder, *self.trunk]:
            if isinstance(module, nn.Conv2d | nn.Linear):
                nn.init.orthogonal_(module.weight, gain=2**0.5)
                nn.init.zeros_(module.bias)
        for module, gain in ((self.actor_mean, 0.01), (self.critic, 1.0)):
            nn.init.orthogonal_(module.weight, gain=gain)
            nn.init.zeros_(module.bias)

    def features(self, maps: torch.Tensor, orientation_bin: torch.Tensor) -> torch.Tensor:
        """The trunk's output (``hidden`` wide) that the actor and the critic read."""
        encoded = self.encoder(maps).flatten(1)
        return self.trunk(torch.cat([encoded, self.orientation(orientation_bin)], dim=1))

    def _run(self, maps: torch.Tensor, orientation_bin: torch.Tensor):
        """The Gaussian's (bounded) mean over the pre-squash goal, and the value."""
        h = self.features(maps, orientation_bin)
        bound = self.config.mean_bound
        return bound * torch.tanh(self.actor_mean(h) / bound), self.critic(h)

    def value(self, maps: torch.Tensor, orientation_bin: torch.Tensor) -> torch.Tensor:
        """The critic's value for a batch."""
        return self._run(maps, orientation_bin)[1]

    def forward(self, maps: torch.Tensor, orientation_bin: torch.Tensor):
        """What the exported model computes: the deterministic goal ``sigmoid(mean)`` in [0, 1]^2, the value,
        and the Gaussian's standard deviation in logit space (one per batch row) for sampling goals."""
        mean, value = self._run(maps, orientation_bin)
        return torch.sigmoid(mean), value, self.actor_log_std.exp().expand(mean.shape[0], 2)

    def distribution(self, maps: torch.Tensor, orientation_bin: torch.Tensor):
        """The Gaussian over the pre-squash goal, and the value (for training)."""
        mean, value = self._run(maps, orientation_bin)
        return torch.distributions.Normal(mean, self.actor_log_std.exp()), value
