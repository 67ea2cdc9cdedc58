"""The paper's network (``policy_net.PolicyNet``) as a stable-baselines3 actor-critic policy.

PPO samples actions from the network's Gaussian over the goal's pre-sigmoid (x, y); the environment applies
the sigmoid (``LookaroundEnv(action="logit")``). The ratio of PPO is the same on either side of the
sigmoid (its Jacobian cancels), so training there is exact, and the exported ONNX (``goal = sigmoid(mean)``)
is the deterministic policy.

The critic is the network's own value head (``critic="shared"``, the paper's), or ``critic="timed"``: a
second copy of the encoder and trunk whose head also reads the episode's remaining time. The return still to
come in a 300-step episode depends on how much of it is left, which the maps do not show; and a critic of its
own cannot pull the actor's features with its loss. Only the actor is exported, so the daemon's model is the
same either way.
"""

import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn

from lookaround_models.policy_net import PolicyNet, PolicyNetConfig

CRITICS = ("shared", "timed")


class TimedCritic(nn.Module):
    """The value from a ``PolicyNet``'s features (its own copy) and the fraction of the episode left."""

    def __init__(self, config: PolicyNetConfig, width: int = 64):
        super().__init__()
        self.body = PolicyNet(config)
        self.head = nn.Sequential(nn.Linear(config.hidden + 1, width), nn.ReLU(), nn.Linear(width, 1))

    def forward(self, maps: torch.Tensor, orientation_bin: torch.Tensor, time_left: torch.Tensor):
        h = self.body.features(maps, orientation_bin)
        return self.head(torch.cat([h, time_left.reshape(-1, 1)], dim=1))


class PaperPolicy(ActorCriticPolicy):
    """SB3 wrapper over ``PolicyNet``: the network is ``self.net``; SB3's own MLP heads are not built.

    ``net_config`` (a dict of ``PolicyNetConfig`` fields but ``map_size``, which comes from the observation
    space) and ``critic`` (one of ``CRITICS``) are passed through ``policy_kwargs``.
    """

    def __init__(
        self,
        observation_space,
        action_space,
        lr_schedule,
        net_config: dict | None = None,
        critic: str = "shared",
        **kw,
    ):
        if critic not in CRITICS:
            raise ValueError(f"critic {critic!r}: expected one of {', '.join(CRITICS)}")
        map_size = int(observation_space["maps"].shape[-1])
        self.net_config = PolicyNetConfig(map_size=map_size, **(net_config or {}))
        self.critic_kind = critic
        super().__init__(observation_space, action_space, lr_schedule, **kw)

    def _build(self, lr_schedule) -> None:
        self.net = PolicyNet(self.net_config)
        self.timed_critic = TimedCritic(self.net_config) if self.critic_kind == "timed" else None
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    @staticmethod
    def _inputs(obs):
        return obs["maps"].float(), obs["orientation_bin"].reshape(-1).long()

    def _timed_value(self, obs, inputs):
        return self.timed_critic(*inputs, obs["time_left"].float())

    def _dist_value(self, obs):
        inputs = self._inputs(obs)
        dist, value = self.net.distribution(*inputs)
        return dist, value if self.timed_critic is None else self._timed_value(obs, inputs)

    def forward(self, obs, deterministic: bool = False):
        dist, value = self._dist_value(obs)
        actions = dist.mean if deterministic else dist.sample()
        return actions, value, dist.log_prob(actions).sum(dim=-1)

    def evaluate_actions(self, obs, actions: torch.Tensor):
        dist, value = self._dist_value(obs)
        return value, dist.log_prob(actions).sum(dim=-1), dist.entropy().sum(dim=-1)

    def predict_values(self, obs) -> torch.Tensor:
        inputs = self._inputs(obs)
        return self.net.value(*inputs) if self.timed_critic is None else self._timed_value(obs, inputs)

    def _predict(self, observation, deterministic: bool = False) -> torch.Tensor:
        return self.forward(observation, deterministic)[0]
