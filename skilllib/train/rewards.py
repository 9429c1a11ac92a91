"""Intrinsic rewards for skill discovery, batched over numpy arrays or torch tensors.

Every function takes ``log_q`` of shape (B, N), the discriminator's log-posterior
``log q_φ(ω_n | s')`` over the N primitives, and returns a (B,) reward of the same array type.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["REWARDS", "entropy", "lts_reward", "paper_eq10_reward"]


def _is_torch(x: Any) -> bool:
    return type(x).__module__.startswith("torch")


def entropy(z: Any) -> Any:
    """``H(z) = -Σ_n z_n log z_n`` over the last axis, with ``0·log 0 = 0``."""
    if _is_torch(z):
        import torch

        return -torch.special.xlogy(z, z).sum(dim=-1)
    z = np.asarray(z)
    safe = np.where(z > 0, z, 1.0)
    return -(z * np.log(safe)).sum(axis=-1).astype(z.dtype, copy=False)


def lts_reward(log_q: Any, z: Any, alpha: float = 1.0) -> Any:
    """The LTS ``kl`` reward: ``r = log N + Σ_n z_n log q_φ(ω_n|s') + α·H(z)``.

    With ``α = 1`` this equals ``log N - KL(z ‖ q_φ(·|s'))``, highest where the posterior equals
    ``z``. For one-hot ``z = ω_i`` it is DIAYN's ``log q_φ(ω_i|s') - log p(ω_i)`` with a uniform
    prior, whatever ``α``.
    """
    n = log_q.shape[-1]
    if _is_torch(log_q):  # three fused ops: Σ (z log q - α z log z), then + log N
        import torch

        reward = torch.sub(z * log_q, torch.special.xlogy(z, z), alpha=alpha).sum(dim=-1)
        return reward.add_(math.log(n))
    return math.log(n) + np.sum(z * log_q, axis=-1) + alpha * entropy(z)


def paper_eq10_reward(log_q: Any, z: Any, alpha: float = 1.0) -> Any:
    """The reward as printed in the paper (eq. 10): ``r = (1/N)·‖log q_φ(·|s') + α·z‖_2``.

    Kept for ablations only: it grows as ``log q`` becomes very negative and gives no incentive
    for intermediate posteriors.
    """
    n = log_q.shape[-1]
    v = log_q + alpha * z
    if _is_torch(v):
        return v.norm(dim=-1) / n
    return np.linalg.norm(v, axis=-1) / n


#: reward names accepted by the trainer config
REWARDS = {"kl": lts_reward, "paper-eq10": paper_eq10_reward}
