"""A residual master: PPO's action distribution centred on the scripted smooth transition.

A transition master that can represent the smooth controller's schedule should never do worse
than it, yet a PPO master started from scratch often does (it has to find the schedule first).
Here the policy's action logits (or Gaussian mean) are

    prior(obs) + action_net(latent),

where ``prior`` is the smooth controller's choice (:class:`meta.controllers.SmoothController`),
computed from the meta observation alone (its start and target one-hots and the share of the
horizon elapsed give the decision index), and ``action_net`` is SB3's small-gain linear head
(≈ 0 at initialisation). So the deterministic master at step 0 *is* the smooth controller, and
training learns a correction (``MetaConfig(residual=True, steps=0)`` exports the smooth
controller itself, the correction zeroed: ``meta ship``'s third candidate):

- weights mode: the Gaussian mean is ``log w_smooth + correction`` (the smooth weights as
  logits, floored at 1e-6 as the controller emits them);
- path mode: the categorical logits over k are ``bias · onehot(k_smooth) + correction``, so the
  smooth k is the argmax and is sampled with probability ``e^bias / (e^bias + K)`` at first
  (bias 3, K 10: 0.67), the other k's explored;
- latent mode: the same bias on the one-hots of (start, target, k_smooth).

The prior lives inside the policy's torch graph, so the ONNX export, ``MasterController`` and
the judge see an ordinary master: nothing downstream knows it is residual.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import MlpExtractor
from torch import nn

from meta.controllers import WEIGHT_FLOOR, SmoothController
from skilllib.errors import InvalidInputError

__all__ = ["ResidualPolicy", "SmoothPrior", "residual_policy_kwargs"]


class SmoothPrior(nn.Module):
    """The smooth controller's action (logits or logit-weights) from a batch of meta obs."""

    def __init__(self, mode: str, n_skills: int, K: int, hold: int, horizon: int, window: int,
                 bias: float = 3.0):
        super().__init__()
        if mode not in ("path", "weights", "latent"):
            raise InvalidInputError(f"unknown mode {mode!r}; known: path, weights, latent")
        if not bias > 0:
            raise InvalidInputError(f"bias must be > 0, got {bias!r}")
        script = SmoothController(mode, n_skills, K, hold=hold, horizon=horizon, window=window)
        decisions = math.ceil(horizon / hold)  # the last index a meta obs can carry
        schedule = [script.schedule(m) for m in range(decisions + 1)]
        self.mode, self.n, self.K, self.bias = mode, int(n_skills), int(K), float(bias)
        self.per_decision = float(horizon) / float(hold)
        self.last = decisions
        self.register_buffer("k_table", torch.tensor([k for k, _ in schedule], dtype=torch.long))
        self.register_buffer("a_table", torch.tensor([a for _, a in schedule],
                                                     dtype=torch.float32))
        self.register_buffer("k_range", torch.arange(self.K + 1))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        n = self.n
        start = obs[..., -2 * n - 1:-n - 1]
        target = obs[..., -n - 1:-1]
        m = torch.clamp(torch.round(obs[..., -1] * self.per_decision), 0, self.last).long()
        if self.mode == "weights":
            a = self.a_table[m].unsqueeze(-1)
            w = (1.0 - a) * start + a * target
            return torch.log(torch.clamp(w, min=WEIGHT_FLOOR))
        k = (self.k_range == self.k_table[m].unsqueeze(-1)).to(obs.dtype)
        if self.mode == "path":
            return self.bias * k
        return self.bias * torch.cat([start, target, k], dim=-1)


class _Head(nn.Module):
    """``prior(obs) + linear(latent)`` from the extractor's ``[latent, obs]``."""

    def __init__(self, linear: nn.Module, prior: SmoothPrior, latent_dim: int):
        super().__init__()
        self.linear, self.prior, self.latent_dim = linear, prior, int(latent_dim)

    def forward(self, latent_and_obs: torch.Tensor) -> torch.Tensor:
        latent = latent_and_obs[..., :self.latent_dim]
        obs = latent_and_obs[..., self.latent_dim:]
        return self.prior(obs) + self.linear(latent)

    @torch.no_grad()
    def zero_correction(self) -> None:
        """Zero the learned correction: the head then outputs the smooth controller's choice."""
        for parameter in self.linear.parameters():
            parameter.zero_()


class _PassObs(MlpExtractor):
    """SB3's MLP extractor whose actor output also carries the observation (for the prior)."""

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        return torch.cat([super().forward_actor(features), features], dim=-1)


class ResidualPolicy(ActorCriticPolicy):
    """SB3's ``MlpPolicy`` with the smooth controller's action added to its output (see the
    module doc); ``prior`` holds :class:`SmoothPrior`'s arguments."""

    def __init__(self, *args: Any, prior: dict[str, Any], **kwargs: Any):
        self.prior_spec = dict(prior)
        super().__init__(*args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = _PassObs(self.features_dim, net_arch=self.net_arch,
                                      activation_fn=self.activation_fn, device=self.device)

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)  # the linear head, initialised with SB3's gain 0.01
        self.action_net = _Head(self.action_net, SmoothPrior(**self.prior_spec),
                                self.mlp_extractor.latent_dim_pi)
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1),
                                              **self.optimizer_kwargs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "prior": self.prior_spec}


def residual_policy_kwargs(mode: str, n_skills: int, K: int, hold: int, horizon: int,
                           window: int, bias: float = 3.0) -> dict[str, Any]:
    """``policy_kwargs`` for PPO with :class:`ResidualPolicy`."""
    return {"prior": {"mode": mode, "n_skills": int(n_skills), "K": int(K), "hold": int(hold),
                      "horizon": int(horizon), "window": int(window), "bias": float(bias)}}
