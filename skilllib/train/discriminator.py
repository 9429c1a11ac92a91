"""The skill discriminator ``q_φ(ω | s)``: an MLP of the state with a softmax over N primitives."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from skilllib.errors import InvalidInputError

__all__ = ["Discriminator", "soft_cross_entropy"]


class Discriminator(nn.Module):
    """``log q_φ(ω_n | s)`` for the N primitives, from the full observation.

    ``input_dims`` selects the observation dimensions it looks at (None: all), and the selected
    values are normalised as ``(x - shift) / scale`` (identity until :meth:`set_normalisation`),
    both inside the module: an exported graph takes the full observation and reproduces them.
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
            raise InvalidInputError(f"discriminator input dims {dims} do not fit obs_dim={obs_dim}")
        self.obs_dim = int(obs_dim)
        self.n_skills = int(n_skills)
        self.register_buffer("input_dims", torch.tensor(dims, dtype=torch.long))
        self.all_dims = dims == list(range(obs_dim))
        self.register_buffer("shift", torch.zeros(len(dims)))
        self.register_buffer("scale", torch.ones(len(dims)))
        # whether set_normalisation ran: a buffer, so checkpoints and resumes keep it
        self.register_buffer("normalised", torch.zeros((), dtype=torch.bool))
        modules: list[nn.Module] = []
        width = len(dims)
        for _ in range(layers):
            modules += [nn.Linear(width, hidden), nn.ReLU()]
            width = hidden
        modules.append(nn.Linear(width, n_skills))
        self.net = nn.Sequential(*modules)

    def features(self, obs: torch.Tensor) -> torch.Tensor:
        """What the MLP sees of observations (B, obs_dim): the selected dims, normalised."""
        x = obs if self.all_dims else obs.index_select(-1, self.input_dims)
        if bool(self.normalised):
            x = (x - self.shift) / self.scale
        return x

    @torch.no_grad()
    def set_normalisation(self, shift, scale) -> None:
        """Normalise the selected dims as ``(x - shift) / scale`` from now on (scale > 0)."""
        shift = torch.as_tensor(shift, dtype=torch.float32).reshape(-1)
        scale = torch.as_tensor(scale, dtype=torch.float32).reshape(-1)
        n = len(self.input_dims)
        if shift.shape != (n,) or scale.shape != (n,):
            raise InvalidInputError(f"normalisation needs {n} shifts and scales, got {tuple(shift.shape)}"
                                    f" and {tuple(scale.shape)}")
        if not bool(torch.isfinite(shift).all()) or not bool((scale > 0).all()) or not bool(
                torch.isfinite(scale).all()):
            raise InvalidInputError(f"normalisation shift must be finite and scale finite and > 0, "
                                    f"got {shift.tolist()} and {scale.tolist()}")
        self.shift.copy_(shift)
        self.scale.copy_(scale)
        self.normalised.fill_(True)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Log-posterior (B, N) over the primitives for observations (B, obs_dim)."""
        return torch.log_softmax(self.net(self.features(obs)), dim=-1)


def soft_cross_entropy(log_q: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    """``L(φ) = -E[Σ_n z_n log q_φ(ω_n | s')]``; DIAYN's loss when ``z`` is one-hot."""
    return -(z * log_q).sum(dim=-1).mean()
