"""One stacked critic for both SAC flavours: ``n_critics`` Q-networks as stacked weights.

Layer l holds ``weights[l]`` (n_critics, in, out) and ``biases[l]`` (n_critics, 1, out), so one
batched matmul per layer runs every Q-network (the online pair and the target pair alike). For a
``Box`` action space the input is ``concat(features, action)`` and the output one value, SB3's
``ContinuousCritic``; for a ``Discrete`` one the input is the features and the output one value
per action, :class:`skilllib.train.discrete_sac.DiscreteCritic`.
"""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from skilllib.train.fast.passes import linears, stacked_mlp, stacked_parameters

__all__ = ["StackedCritic"]


class StackedCritic(BaseModel):
    """``n_critics`` Q-networks of one architecture, stacked; see the module docstring.

    ``q_values`` returns (n_critics, B, out); ``forward`` returns the tuple of (B, out) that
    SB3's critics return, so SB3 code that calls a critic still works.
    """

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space,
                 net_arch: list[int], features_extractor: BaseFeaturesExtractor,
                 features_dim: int, activation_fn: type[nn.Module] = nn.ReLU,
                 normalize_images: bool = True, n_critics: int = 2,
                 share_features_extractor: bool = False):
        super().__init__(observation_space, action_space, features_extractor=features_extractor,
                         normalize_images=normalize_images)
        if activation_fn is not nn.ReLU:
            raise ValueError(f"StackedCritic supports ReLU activations, got {activation_fn}")
        if share_features_extractor:
            raise ValueError("StackedCritic does not share the actor's features extractor")
        self.n_critics = int(n_critics)
        self.share_features_extractor = False
        if isinstance(action_space, spaces.Box):
            self.takes_action = True
            sizes = [features_dim + int(np.prod(action_space.shape)), *net_arch, 1]
        elif isinstance(action_space, spaces.Discrete):
            self.takes_action = False
            sizes = [features_dim, *net_arch, int(action_space.n)]
        else:
            raise TypeError(f"StackedCritic needs a Box or Discrete action space, got "
                            f"{action_space}")
        self.weights, self.biases = stacked_parameters(sizes, self.n_critics)

    def q_values(self, obs: torch.Tensor, actions: torch.Tensor | None = None) -> torch.Tensor:
        """Q-values (n_critics, B, out) through autograd (the training step has its own pass)."""
        x = self.extract_features(obs, self.features_extractor)
        if self.takes_action:
            x = torch.cat([x, actions], dim=1)
        return stacked_mlp(list(self.weights), list(self.biases), x, self.n_critics)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, ...]:
        return tuple(self.q_values(obs, actions).unbind(0))

    @torch.no_grad()
    def load_from(self, critic: nn.Module) -> StackedCritic:
        """Copy the weights of a critic of separate Q-networks (``critic.q_networks``: SB3's
        ``ContinuousCritic``, :class:`~skilllib.train.discrete_sac.DiscreteCritic`)."""
        for c, q_net in enumerate(critic.q_networks):
            for layer, linear in enumerate(linears(q_net)):
                self.weights[layer][c].copy_(linear.weight.T)
                self.biases[layer][c, 0].copy_(linear.bias)
        return self
