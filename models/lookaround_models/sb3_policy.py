"""The paper's network (``policy_net.PolicyNet``) as a stable-baselines3 actor-critic policy.

PPO samples actions from the network's Gaussian over the goal's pre-sigmoid (x, y); the environment applies
the sigmoid (``LookaroundEnv(action="logit")``). The ratio of PPO is the same on either side of the
sigmoid (its Jacobian cancels), so training there is exact, and the exported ONNX (``goal = sigmoid(mean)``)
is the deterministic policy.
"""

import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from lookaround_models.policy_net import PolicyNet, PolicyNetConfig


class PaperPolicy(ActorCriticPolicy):
    """SB3 wrapper over ``PolicyNet``: the network is ``self.net``; SB3's own MLP heads are not built.

    ``net_config`` (a dict of ``PolicyNetConfig`` fields but ``map_size``, which comes from the observation
    space) is passed through ``policy_kwargs``.
    """

    def __init__(self, observation_space, action_space, lr_schedule, net_config: dict | None = None, **kw):
        map_size = int(observation_space["maps"].shape[-1])
        self.net_config = PolicyNetConfig(map_size=map_size, **(net_config or {}))
        super().__init__(observation_space, action_space, lr_schedule, **kw)

    def _build(self, lr_schedule) -> None:
        self.net = PolicyNet(self.net_config)
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    @staticmethod
    def _inputs(obs):
        return obs["maps"].float(), obs["orientation_bin"].reshape(-1).long()

    def forward(self, obs, deterministic: bool = False):
        dist, value = self.net.distribution(*self._inputs(obs))
        actions = dist.mean if deterministic else dist.sample()
        return actions, value, dist.log_prob(actions).sum(dim=-1)

    def evaluate_actions(self, obs, actions: torch.Tensor):
        dist, value = self.net.distribution(*self._inputs(obs))
        return value, dist.log_prob(actions).sum(dim=-1), dist.entropy().sum(dim=-1)

    def predict_values(self, obs) -> torch.Tensor:
        return self.net.value(*self._inputs(obs))

    def _predict(self, observation, deterministic: bool = False) -> torch.Tensor:
        return self.forward(observation, deterministic)[0]
