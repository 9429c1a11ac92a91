"""The squashed-Gaussian actor of SB3's SAC, its sample, log-probability and gradients by hand.

:func:`sample_squashed` is SB3's ``action_log_prob`` in a few fused operations (the same noise
draws in the same order, no ``torch.distributions`` objects); :class:`ActorPass` keeps what the
hand-written backward needs, so the actor's update builds no autograd graph.
tests/test_sac.py compares both with SB3.
"""

from __future__ import annotations

import math

import torch
from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN, Actor

from skilllib.train.autograd import graph_free
from skilllib.train.fast.passes import (
    BoundLinear,
    bind,
    linear_stack_backward,
    linear_stack_forward,
    linears,
)

__all__ = ["ActorPass", "actor_layers", "mean_log_std", "sample_fast", "sample_squashed"]

_HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)
_SQUASH_EPS = 1e-6  # SB3's SquashedDiagGaussianDistribution epsilon
_ONE = torch.ones(())


def mean_log_std(actor: Actor, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The actor's Gaussian mean and clamped log-std (B, A) through its modules."""
    latent = actor.latent_pi(actor.extract_features(obs, actor.features_extractor))
    return actor.mu(latent), torch.clamp(actor.log_std(latent), LOG_STD_MIN, LOG_STD_MAX)


def sample_fast(hidden: list[BoundLinear], heads: tuple[BoundLinear, BoundLinear],
                 obs: torch.Tensor) -> torch.Tensor:
    """The action of :func:`sample_squashed` without module calls or the log-probability, from
    :func:`actor_layers`."""
    mu, log_std = heads
    latent, _ = linear_stack_forward(hidden, obs, relu_last=True)
    mean = torch.addmm(mu.bias, latent, mu.weight_t)
    log_std = torch.clamp(torch.addmm(log_std.bias, latent, log_std.weight_t),
                          LOG_STD_MIN, LOG_STD_MAX)
    return torch.tanh(torch.addcmul(mean, torch.empty_like(mean).normal_(), log_std.exp()))


def sample_squashed(actor: Actor, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(tanh(u), log π)`` with ``u ~ N(mean, std)``: SB3's ``action_log_prob`` in fewer ops.

    The noise is drawn as ``torch.distributions.Normal.rsample`` draws it (``normal_`` on a
    tensor of the mean's shape); ``log π`` (B,) is SB3's squashed-Gaussian log-probability.
    """
    mean, log_std = mean_log_std(actor, obs)
    eps = torch.empty_like(mean).normal_()
    action = torch.tanh(torch.addcmul(mean, eps, log_std.exp()))
    gaussian = (-0.5 * eps.square() - log_std).sum(dim=1) - _HALF_LOG_2PI * mean.shape[1]
    return action, gaussian - torch.log(1 - action.square() + _SQUASH_EPS).sum(dim=1)


def _clamp_backward(grad: torch.Tensor, x: torch.Tensor, low: float, high: float
                    ) -> torch.Tensor:
    """dL/dx of clamp(x, low, high) given dL/dy: zero where x lies outside [low, high] (the mask
    autograd applies, one kernel instead of two comparisons, an "and" and a product). Looked up
    on the first call, never at import; the lookup rebinds this name to the kernel itself."""
    global _clamp_backward
    _clamp_backward = torch.ops.aten.hardtanh_backward.default
    return _clamp_backward(grad, x, low, high)


def actor_layers(actor: Actor) -> tuple[list[BoundLinear], tuple[BoundLinear, BoundLinear]]:
    """An SB3 ``Actor``'s hidden layers and its ``(mu, log_std)`` heads, bound once."""
    return linears(actor.latent_pi), (bind(actor.mu), bind(actor.log_std))


class ActorPass:
    """The actor's forward on a batch with what its hand-written backward needs."""

    @graph_free
    def __init__(self, layers: tuple[list[BoundLinear], tuple[BoundLinear, BoundLinear]],
                 obs: torch.Tensor):
        self.hidden, self.heads = layers  # actor_layers(actor), bound once
        mu, log_std = self.heads
        self.latent, self.inputs = linear_stack_forward(self.hidden, obs, relu_last=True)
        self.mean = torch.addmm(mu.bias, self.latent, mu.weight_t)
        self.raw_log_std = torch.addmm(log_std.bias, self.latent, log_std.weight_t)
        clamped = torch.clamp(self.raw_log_std, LOG_STD_MIN, LOG_STD_MAX)
        self.std = clamped.exp()
        self.eps = torch.empty_like(self.mean).normal_()
        self.action = torch.tanh(torch.addcmul(self.mean, self.eps, self.std))
        self.one_minus = torch.addcmul(_ONE, self.action, self.action, value=-1.0)
        self.one_minus_eps = self.one_minus + _SQUASH_EPS
        # log π = Σ(-ε²/2 - log σ - log(1 - a² + ε')) - (A/2)·log 2π
        terms = torch.addcmul(clamped, self.eps, self.eps, value=0.5).add_(
            self.one_minus_eps.log())
        self.log_prob = torch.sub(-_HALF_LOG_2PI * self.mean.shape[1], terms.sum(dim=1))

    @graph_free
    def backward(self, rows: int, grad_action: torch.Tensor, grad_log_prob: torch.Tensor,
                 out: list[torch.Tensor] | None = None) -> list[torch.Tensor]:
        """The actor's gradients (in ``actor.parameters()`` order: the hidden layers, ``mu``,
        ``log_std``) from dL/d(action) (rows, A) and dL/d(log π) per row (a scalar tensor);
        written into ``out`` (and that list returned) when given."""
        a, om = self.action[:rows], self.one_minus[:rows]
        # d/du of tanh(u) and of -log(1 - tanh(u)^2 + eps); the Gaussian term's u-path
        # cancels (u - mean = eps·std), leaving -log_std
        squash = torch.mul(a, om).div_(self.one_minus_eps[:rows])
        grad_u = torch.addcmul(grad_action * om, squash, 2 * grad_log_prob)
        grad_log_std = torch.addcmul(-grad_log_prob, grad_u, self.eps[:rows] * self.std[:rows])
        grad_log_std = _clamp_backward(grad_log_std, self.raw_log_std[:rows], LOG_STD_MIN,
                                       LOG_STD_MAX)
        latent = self.latent[:rows]
        mu, log_std = self.heads
        hidden = 2 * len(self.hidden)
        head_out = out[hidden:] if out is not None else [None] * 4
        heads = [torch.mm(grad_u.t(), latent, out=head_out[0]),
                 torch.sum(grad_u, dim=0, out=head_out[1]),
                 torch.mm(grad_log_std.t(), latent, out=head_out[2]),
                 torch.sum(grad_log_std, dim=0, out=head_out[3])]
        grad_latent = torch.addmm(torch.mm(grad_u, mu.weight), grad_log_std, log_std.weight)
        grads, _ = linear_stack_backward(self.hidden, self.inputs, self.latent, grad_latent,
                                         relu_last=True, rows=rows,
                                         out=out[:hidden] if out is not None else None)
        return out if out is not None else grads + heads
