"""The skill discriminator ``q_φ(ω | s)``: an MLP of the state with a softmax over N primitives."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

__all__ = ["Discriminator", "soft_cross_entropy"]


class Discriminator(nn.Module):
    """``log q_φ(ω_n | s)`` for the N primitives, from the full observation.

    ``input_dims`` selects the observation dimensions it looks at (None: all), inside the
    module, so an exported graph still takes the full observation.
    """

    def __init__(
        self,
        obs_dim: int,
        n_skills: int,
        hidden: int = 32,
        layers: int = 3,
        input_dims: Sequence[int] | None = None,
    ):
        super().__init__()
        dims = list(range(obs_dim)) if input_dims is None else [int(d) for d in input_dims]
        if not dims or min(dims) < 0 or max(dims) >= obs_dim:
            raise ValueError(f"discriminator input dims {dims} do not fit obs_dim={obs_dim}")
        self.obs_dim = int(obs_dim)
        self.n_skills = int(n_skills)
        self.register_buffer("input_dims", torch.tensor(dims, dtype=torch.long))
        self.all_dims = dims == list(range(obs_dim))
        modules: list[nn.Module] = []
        width = len(dims)
        for _ in range(layers):
            modules += [nn.Linear(width, hidden), nn.ReLU()]
            width = hidden
        modules.append(nn.Linear(width, n_skills))
        self.net = nn.Sequential(*modules)

    def features(self, obs: torch.Tensor) -> torch.Tensor:
        """What the MLP sees of observations (B, obs_dim): the selected dims."""
        if self.all_dims:
            return obs
        return obs.index_select(-1, self.input_dims)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Log-posterior (B, N) over the primitives for observations (B, obs_dim)."""
        return torch.log_softmax(self.net(self.features(obs)), dim=-1)


def soft_cross_entropy(log_q: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    """``L(φ) = -E[Σ_n z_n log q_φ(ω_n | s')]``; DIAYN's loss when ``z`` is one-hot."""
    return -(z * log_q).sum(dim=-1).mean()
