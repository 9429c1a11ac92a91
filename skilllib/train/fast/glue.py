"""The SB3 glue of the fast path: mode switches, flat batches, warmup draws, fused optimiser
steps and the bound critic pair that :class:`~skilllib.train.fast.sac.FastSAC` and
:class:`~skilllib.train.fast.discrete_sac.FastDiscreteSAC` share."""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import FlattenExtractor
from torch import nn

from skilllib.train.fast.adam import FusedAdamStep, flatten_into_one

__all__ = ["begin_train", "bind_critic_pair", "check_flat", "fused_steps", "is_flat_batch",
           "set_training_mode_fast", "uniform_box", "warmup_actions"]


def set_training_mode_fast(policy: nn.Module, mode: bool, full) -> None:
    """SB3 switches the policy's mode around every collection step and every ``train()``;
    walking all modules costs ~0.1 ms each time, and without batch norm or dropout the mode
    changes nothing, so only the flags are set then (``full(mode)`` otherwise)."""
    if not hasattr(policy, "_mode_free"):
        policy._mode_free = not any(isinstance(m, (nn.modules.batchnorm._BatchNorm,
                                                   nn.modules.dropout._DropoutNd))
                                    for m in policy.modules())
    if not policy._mode_free:
        full(mode)
        return
    policy.training = mode
    for name in ("actor", "critic"):
        getattr(policy, name).training = mode


def is_flat_batch(observation, space: spaces.Space) -> bool:
    """Whether ``observation`` is a float32 batch (B, *space.shape), what collection passes."""
    return (isinstance(observation, np.ndarray) and observation.dtype == np.float32
            and observation.ndim == 2 and observation.shape[1:] == space.shape)


def uniform_box(space: spaces.Space) -> bool:
    """Whether ``space`` is a float Box bounded on both sides in every dim, so that gymnasium's
    ``Box.sample`` is one uniform draw per dim (what :func:`warmup_actions` vectorises)."""
    return (isinstance(space, spaces.Box) and space.dtype.kind == "f"
            and bool(space.bounded_below.all()) and bool(space.bounded_above.all()))


def warmup_actions(space: spaces.Box, n: int) -> np.ndarray:
    """``np.array([space.sample() for _ in range(n)])`` as one draw: the same numbers from the
    space's generator, in the same order, leaving it in the same state (for a
    :func:`uniform_box`, ``Box.sample`` draws ``uniform(low, high)`` in C order, and its
    normal and exponential draws for unbounded dims are empty); about 80 µs a row less here."""
    if not uniform_box(space):
        raise TypeError(f"warmup_actions needs a float Box bounded in every dim, got {space}")
    rows = space.np_random.uniform(low=space.low.reshape(-1), high=space.high.reshape(-1),
                                   size=(int(n), space.low.size))
    return rows.astype(space.dtype).reshape(int(n), *space.shape)


def fused_steps(model) -> dict[str, FusedAdamStep]:
    """Fast steps for an SB3 SAC-like model's actor, critic and (when learned) entropy
    coefficient optimisers; the entropy optimiser is rebuilt as a fused Adam first."""
    if model.ent_coef_optimizer is not None:
        model.ent_coef_optimizer = torch.optim.Adam([model.log_ent_coef],
                                                    lr=model.lr_schedule(1), fused=True)
    steps = {"actor": FusedAdamStep(model.actor.optimizer),
             "critic": FusedAdamStep(model.critic.optimizer)}
    if model.ent_coef_optimizer is not None:
        steps["ent_coef"] = FusedAdamStep(model.ent_coef_optimizer)
    return steps


def bind_critic_pair(model) -> None:
    """Bind a stacked-critic model's critic and target tensors once, after :func:`fused_steps`
    (which moves the parameters into flat buffers): ``_critic_layers`` and ``_target_layers``
    (weights and biases as plain lists: indexing an ``nn.ParameterList`` costs more than the
    arithmetic here), ``_critic_t`` (the weights' transposed views), and ``_target_flat`` /
    ``_online_flat``, the target pair as one buffer laid out as the critic optimiser's, so one
    ``lerp_`` updates it."""
    with torch.no_grad():
        model._critic_layers = (list(model.critic.weights), list(model.critic.biases))
        model._target_layers = (list(model.critic_target.weights),
                                list(model.critic_target.biases))
        model._critic_t = [w.transpose(1, 2) for w in model._critic_layers[0]]
    if [p.shape for p in model.critic_target.parameters()] != [
            p.shape for p in model._steps["critic"].params]:
        raise AssertionError("the critic optimiser's parameters are not the critic's")
    model._target_flat = flatten_into_one(list(model.critic_target.parameters()))
    model._online_flat = model._steps["critic"].flat


def begin_train(model) -> None:
    """What SB3's SAC ``train()`` does first: training mode and the learning-rate schedule."""
    model.policy.set_training_mode(True)
    optimizers = [model.actor.optimizer, model.critic.optimizer]
    if model.ent_coef_optimizer is not None:
        optimizers.append(model.ent_coef_optimizer)
    model._update_learning_rate(optimizers)


def check_flat(model) -> None:
    """The hand-written passes assume flat Box observations and SB3's Flatten extractor."""
    space = model.observation_space
    if not isinstance(space, spaces.Box) or len(space.shape) != 1:
        raise TypeError(f"{type(model).__name__} needs a flat Box observation space, got {space}")
    extractors = [model.actor.features_extractor, model.critic.features_extractor]
    if not all(isinstance(e, FlattenExtractor) for e in extractors):
        raise TypeError(f"{type(model).__name__} needs SB3's FlattenExtractor")
