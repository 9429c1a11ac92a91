"""Latent smoothness: a term that makes the skill policy change gradually along a transition path.

The paper's objective pays a transitional latent ``z_{i,j,k}`` for states the discriminator
places between ω_i and ω_j, but nothing asks neighbouring latents on a path to act alike: on
HalfCheetah the policy switches gait whole between z_{i,j,k} and z_{i,j,k+1} (issue 12's
largest jumps, 0.31–0.52, on pairs whose path crosses no third primitive). This module adds to
the actor's loss (an option, off by default; a method beyond the paper)

    λ · E_{s, (i, j), k} ‖ tanh μ(s, z_{i,j,k}) − tanh μ(s, z_{i,j,k+1}) ‖²,

the squared change of the deterministic action between neighbouring latents of a path, for the
batch's states s, an ordered pair i ≠ j and k uniform in 0..K-1 per row: CAPS' spatial
smoothness term (Mysore et al. 2021) taken along the latent instead of the state. Only the
Gaussian mean's branch of the actor is penalised (the entropy term keeps the exploration).

The gradient is written out like the rest of :class:`skilllib.train.fast.sac.FastSAC`'s update
(one forward and backward of the actor's mean over the 2B rows, no autograd);
:meth:`LatentSmoothness.loss` is the same term through autograd, which the tests compare it
with. The draws come from torch's global generator, which checkpoints save.
"""

from __future__ import annotations

import torch

from skilllib.errors import InvalidInputError
from skilllib.train.autograd import graph_free
from skilllib.train.fast.passes import (
    BoundLinear,
    linear_stack_backward,
    linear_stack_forward,
)

__all__ = ["LatentSmoothness"]


def _term_metrics(term: torch.Tensor) -> dict[str, torch.Tensor]:
    """The term per step (before its weight), from a (K,) stack."""
    return {"train/latent_smoothness": term.reshape(-1)}


class LatentSmoothness:
    """The latent smoothness term for skill policies over ``concat(s, z)`` (see module doc)."""

    def __init__(self, weight: float, n_skills: int, obs_dim: int, K: int = 10, record=None):
        if not weight > 0:
            raise InvalidInputError(f"the latent smoothness weight must be > 0, got {weight!r}")
        if int(K) != K or K < 1:
            raise InvalidInputError(f"K must be an integer >= 1, got {K!r}")
        self.weight, self.n, self.obs_dim, self.K = float(weight), int(n_skills), int(obs_dim), int(K)
        self.last: torch.Tensor | None = None  # the last step's term (before the weight)
        # record(reduce, *tensors): where the term goes as ``train/latent_smoothness`` (e.g. the
        # skill objective's deferred metrics, so that checkpoints keep its sums)
        self.record = record

    def pairs(self, obs: torch.Tensor) -> torch.Tensor:
        """``[concat(s, z_{i,j,k}); concat(s, z_{i,j,k+1})]`` (2B rows) for the batch's states."""
        rows = len(obs)
        i = torch.randint(self.n, (rows,))
        j = (i + 1 + torch.randint(self.n - 1, (rows,))) % self.n
        k = torch.randint(self.K, (rows,)).to(obs.dtype)
        eye = torch.eye(self.n, dtype=obs.dtype)
        state = obs[:, :self.obs_dim]
        halves = []
        for step in (k, k + 1):
            m = (step / self.K).unsqueeze(1)
            z = eye[i] * (1 - m) + eye[j] * m
            halves.append(torch.cat([state, z], dim=1))
        return torch.cat(halves)

    def loss(self, mean_fn, x: torch.Tensor) -> torch.Tensor:
        """The weighted term through autograd, for the rows :meth:`pairs` gave; ``mean_fn(x)``
        is the actor's Gaussian mean."""
        a = torch.tanh(mean_fn(x))
        rows = len(x) // 2
        return self.weight * (a[:rows] - a[rows:]).square().sum(dim=1).mean()

    @graph_free
    def add_grads(self, layers: tuple[list[BoundLinear], tuple[BoundLinear, BoundLinear]],
                  x: torch.Tensor, grads: list[torch.Tensor]) -> None:
        """Add the term's gradient to the actor's ``grads`` (in ``actor.parameters()`` order:
        hidden layers, ``mu``, ``log_std``), in place, for the rows :meth:`pairs` gave."""
        hidden, (mu, _) = layers
        rows = len(x) // 2
        latent, inputs = linear_stack_forward(hidden, x, relu_last=True)
        a = torch.tanh(torch.addmm(mu.bias, latent, mu.weight_t))
        diff = a[:rows] - a[rows:]
        self.last = diff.square().sum(dim=1).mean()
        if self.record is not None:
            self.record(_term_metrics, self.last)
        g = diff.mul_(2 * self.weight / rows)
        grad_mean = torch.cat([g, -g]).mul_(1 - a.square())  # through tanh
        n_hidden = 2 * len(hidden)
        grads[n_hidden].add_(torch.mm(grad_mean.t(), latent))
        grads[n_hidden + 1].add_(grad_mean.sum(dim=0))
        hidden_grads, _ = linear_stack_backward(hidden, inputs, latent,
                                                torch.mm(grad_mean, mu.weight), relu_last=True)
        for total, part in zip(grads[:n_hidden], hidden_grads):
            total.add_(part)
