"""The exploration policy network of Look Around (paper, supplementary "Implementation details on pi").

Input: a 2 x K x K map stack (channel 0: the disagreement map H, channel 1: the explored map M with the agent
drawn in, both in [0, 1]) and the agent's orientation as one of ``ORIENTATION_BINS`` bins of 5 degrees.
Five 3x3 convolutions with max-pooling encode the maps; the orientation goes through an embedding and is
concatenated; two linear layers of 256 follow. The actor is a Gaussian over the goal's pre-squash (x, y);
the goal is ``sigmoid`` of it, in [0, 1]^2 of the policy window. The critic is a linear value head.

The ONNX export (``export_policy.py``) is the deterministic actor: ``goal = sigmoid(mean)``, plus the value.
Its interface is what the daemon's ``onnx`` policy checks at load time:

    inputs:  maps            float32 [1, 2, K, K]
             orientation_bin int64   [1]
    outputs: goal            float32 [1, 2]   (x, y) in [0, 1]^2 of the window, x along columns
             value           float32 [1, 1]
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


class PolicyNet(nn.Module):
    """Actor-critic over the [H, M] map stack and the orientation bin."""

    def __init__(self, config: PolicyNetConfig = PolicyNetConfig()):
        super().__init__()
        if config.map_size % 16:
            raise ValueError(f"map_size must be divisible by 16, got {config.map_size}")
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
            nn.Flatten(),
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
        self.actor_log_std = nn.Parameter(torch.zeros(2))
        self.critic = nn.Linear(config.hidden, 1)

    def features(self, maps: torch.Tensor, orientation_bin: torch.Tensor) -> torch.Tensor:
        """The shared trunk's output for a batch."""
        return self.trunk(torch.cat([self.encoder(maps), self.orientation(orientation_bin)], dim=1))

    def forward(self, maps: torch.Tensor, orientation_bin: torch.Tensor):
        """Deterministic goal in [0, 1]^2 and value: what the exported model computes."""
        h = self.features(maps, orientation_bin)
        return torch.sigmoid(self.actor_mean(h)), self.critic(h)

    def distribution(self, maps: torch.Tensor, orientation_bin: torch.Tensor):
        """The Gaussian over the pre-squash goal, and the value (for training)."""
        h = self.features(maps, orientation_bin)
        dist = torch.distributions.Normal(self.actor_mean(h), self.actor_log_std.exp())
        return dist, self.critic(h)
