"""A faster SAC update in stable-baselines3's structure: the same mathematics, fewer operations.

:class:`FastSAC` subclasses ``stable_baselines3.SAC`` and overrides ``train()`` only, so
``learn()``, callbacks, the logger, TensorBoard, the replay buffer and the progress bar stay
SB3's. On the small networks of this project every torch call costs more in dispatch than in
arithmetic, and an autograd backward node more again, so the update is written to make few
calls:

- the twin critics are one :class:`StackedCritic` (each layer's weights stacked, one batched
  matmul per layer for both Q-networks), the online pair and the target pair alike;
- the actor runs once on ``[obs; next_obs]``; its squashed Gaussian is sampled and scored in a
  few fused operations, without ``torch.distributions`` objects, drawing the same normal noise
  in the same order as SB3;
- the gradients of actor, critics and entropy coefficient are written out
  (:mod:`skilllib.train.grads`): no autograd graph is built, and the actor loss reads the
  critics without computing critic gradients that SB3 would throw away, and only their
  gradient with respect to the action;
- every tensor the update reads is bound once (:class:`skilllib.train.grads.BoundLinear`,
  transposed views included): a module attribute read or a ``.t()`` costs a dispatch each time;
- fused Adam steps without ``torch.optim``'s per-call overhead
  (:class:`skilllib.train.optim.FusedAdamStep`: one kernel on one flat buffer per optimiser),
  one ``lerp_`` on the flat target pair for the target update, and the losses computed later
  from each step's tensors, many steps at once (:meth:`skilllib.train.metrics.MetricSums.defer`),
  and recorded as means when SB3 dumps its logs (:class:`skilllib.train.metrics.LogAtDump`);
- collection: the warmup's uniform actions in one draw from the action space's generator
  (gymnasium's ``Box.sample`` costs ~0.1 ms a call, SB3 calls it once per env); the policy's
  ``predict`` takes the vector env's float32 batch without copies and samples with the same
  fused sampler under ``torch.inference_mode``; the mode switches SB3 makes around every
  collection step only set flags (no batch norm or dropout here).

The update is SB3's SAC, step for step: tests/test_sac.py starts both from the same weights,
batch and seeds and compares every parameter after gradient steps.

A replay buffer whose batches pass through a skill objective (``batch_hook`` with
``flush_metrics``) has its metrics logged at each dump too.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.policies import BaseModel
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor
from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN, Actor, SACPolicy
from torch import nn

from skilllib.train.grads import (
    BoundLinear,
    bind,
    graph_free,
    linear_stack_backward,
    linear_stack_forward,
    linears,
    stacked_backward,
    stacked_forward,
    stacked_mlp,
    stacked_parameters,
)
from skilllib.train.metrics import LogAtDump
from skilllib.train.optim import FusedAdamStep, flatten_into_one

__all__ = ["DeterministicRows", "FastSAC", "FastSACPolicy", "StackedCritic", "actor_layers",
           "begin_train", "bind_critic_pair", "fused_steps", "is_flat_batch", "same_start",
           "sample_squashed", "set_training_mode_fast", "uniform_box",
           "warmup_actions"]

_HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)
_SQUASH_EPS = 1e-6  # SB3's SquashedDiagGaussianDistribution epsilon
_ONE = torch.ones(())


class StackedCritic(BaseModel):
    """``n_critics`` Q-networks of one architecture as stacked weights, one matmul per layer.

    Layer l holds ``weights[l]`` (n_critics, in, out) and ``biases[l]`` (n_critics, 1, out); the
    input ``concat(features, action)`` is shared by all critics. ``q_values`` returns
    (n_critics, B, 1); ``forward`` returns the tuple of (B, 1) that SB3's ``ContinuousCritic``
    returns, so SB3 code that calls a critic still works.
    """

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Box,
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
        sizes = [features_dim + int(np.prod(action_space.shape)), *net_arch, 1]
        self.weights, self.biases = stacked_parameters(sizes, self.n_critics)

    def q_values(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q-values (n_critics, B, 1) through autograd (the training step uses its own pass)."""
        x = torch.cat([self.extract_features(obs, self.features_extractor), actions], dim=1)
        return stacked_mlp(list(self.weights), list(self.biases), x, self.n_critics)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, ...]:
        return tuple(self.q_values(obs, actions).unbind(0))

    @torch.no_grad()
    def load_from_sb3(self, critic: nn.Module) -> StackedCritic:
        """Copy the weights of SB3's ``ContinuousCritic`` (``qf0``, ``qf1``, ...) into this one."""
        for c, q_net in enumerate(critic.q_networks):
            for layer, linear in enumerate(linears(q_net)):
                self.weights[layer][c].copy_(linear.weight.T)
                self.biases[layer][c, 0].copy_(linear.bias)
        return self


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


def _mean_log_std(actor: Actor, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    latent = actor.latent_pi(actor.extract_features(obs, actor.features_extractor))
    return actor.mu(latent), torch.clamp(actor.log_std(latent), LOG_STD_MIN, LOG_STD_MAX)


def _sample_fast(hidden: list[BoundLinear], heads: tuple[BoundLinear, BoundLinear],
                 obs: torch.Tensor) -> torch.Tensor:
    """The action of :func:`sample_squashed` without module calls or the log-probability."""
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
    mean, log_std = _mean_log_std(actor, obs)
    eps = torch.empty_like(mean).normal_()
    action = torch.tanh(torch.addcmul(mean, eps, log_std.exp()))
    gaussian = (-0.5 * eps.square() - log_std).sum(dim=1) - _HALF_LOG_2PI * mean.shape[1]
    return action, gaussian - torch.log(1 - action.square() + _SQUASH_EPS).sum(dim=1)


# dL/dx of clamp(x, min, max) given dL/dy: zero where x lies outside [min, max] (the mask autograd
# applies, one kernel instead of two comparisons, an "and" and a product)
_clamp_backward = torch.ops.aten.hardtanh_backward.default


def actor_layers(actor: Actor) -> tuple[list[BoundLinear], tuple[BoundLinear, BoundLinear]]:
    """An SB3 ``Actor``'s hidden layers and its ``(mu, log_std)`` heads, bound once."""
    return linears(actor.latent_pi), (bind(actor.mu), bind(actor.log_std))


class _ActorPass:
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


class FastSACPolicy(SACPolicy):
    """SB3's ``SACPolicy`` with a :class:`StackedCritic` and a fused action sampler."""

    def set_training_mode(self, mode: bool) -> None:
        set_training_mode_fast(self, mode, super().set_training_mode)

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None
                    ) -> StackedCritic:
        kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return StackedCritic(**kwargs).to(self.device)

    def _predict(self, observation: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        with torch.inference_mode():
            if deterministic:
                return torch.tanh(_mean_log_std(self.actor, observation)[0])
            return sample_squashed(self.actor, observation)[0]

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        """SB3's ``predict``; a float32 batch (B, obs_dim), what collection passes, goes
        through without conversions."""
        if not is_flat_batch(observation, self.observation_space):
            return super().predict(observation, state, episode_start, deterministic)
        obs = torch.from_numpy(observation)
        if deterministic or not isinstance(self.actor.features_extractor, FlattenExtractor):
            actions = self._predict(obs, deterministic).numpy()
        else:
            actions = self.sample_squashed_batch(observation)
        return self.unscale_action(actions), state

    def bound_actor(self) -> tuple[list[BoundLinear], tuple[BoundLinear, BoundLinear]]:
        """The actor's layers, bound once (:func:`actor_layers`), for collection and update."""
        if getattr(self, "_bound_actor", None) is None:
            self._bound_actor = actor_layers(self.actor)
        return self._bound_actor

    def sample_squashed_batch(self, observation: np.ndarray) -> np.ndarray:
        """Sampled actions in [-1, 1] (before scaling to the action space's bounds) for a float32
        batch of observations, with the fused sampler and a Flatten features extractor."""
        with torch.no_grad():
            return _sample_fast(*self.bound_actor(), torch.from_numpy(observation)).numpy()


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


def _check_flat(model) -> None:
    """The hand-written passes assume flat Box observations and SB3's Flatten extractor."""
    space = model.observation_space
    if not isinstance(space, spaces.Box) or len(space.shape) != 1:
        raise TypeError(f"{type(model).__name__} needs a flat Box observation space, got {space}")
    extractors = [model.actor.features_extractor, model.critic.features_extractor]
    if not all(isinstance(e, FlattenExtractor) for e in extractors):
        raise TypeError(f"{type(model).__name__} needs SB3's FlattenExtractor")


class DeterministicRows:
    """Mixin for an SB3 off-policy algorithm: once learning starts, the first
    ``deterministic_envs`` of its vector envs act with the policy's deterministic action (the
    squashed Gaussian's mean, a discrete policy's most likely action) and the others sample.

    SAC learns off-policy from both. The replay buffer (so the discriminator and the still
    test) then also holds what a skill does when it is run, as evaluation runs it: a large
    entropy coefficient's samples can hide that a skill's mean action holds a pose still (its
    sampled actions keep the joints moving). No random numbers are drawn for it: every env's
    action is sampled as without it, then the first rows are replaced. The class's
    ``_sample_action`` passes its result through :meth:`_deterministic_rows`.
    """

    deterministic_envs: int = 0

    def _deterministic_rows(self, action: np.ndarray, buffer_action: np.ndarray,
                            learning_starts: int) -> tuple[np.ndarray, np.ndarray]:
        rows = min(int(self.deterministic_envs), len(action))
        if not rows or self.num_timesteps < learning_starts:
            return action, buffer_action
        chosen, _ = self.policy.predict(self._last_obs[:rows], deterministic=True)
        action, buffer_action = np.array(action), np.array(buffer_action)  # copies
        action[:rows] = chosen
        if isinstance(self.action_space, spaces.Box):
            buffer_action[:rows] = self.policy.scale_action(chosen)
        else:
            buffer_action[:rows] = chosen
        return action, buffer_action


class FastSAC(DeterministicRows, LogAtDump, SAC):
    """``stable_baselines3.SAC`` with the update of this module (see its docstring).

    Everything but ``train()`` is SB3's. The optimisers are fused Adam; the critic and its
    target are :class:`StackedCritic`. Not supported: gSDE and n-step ``discounts`` other than a
    scalar gamma per row (both raise).
    """

    policy_aliases = {"MlpPolicy": FastSACPolicy}  # noqa: RUF012
    policy: FastSACPolicy

    def __init__(self, policy: str | type[FastSACPolicy] = "MlpPolicy", env=None,
                 **kwargs: Any):
        if kwargs.get("use_sde"):
            raise ValueError("FastSAC does not support gSDE (use_sde=True)")
        policy_kwargs = dict(kwargs.pop("policy_kwargs", None) or {})
        policy_kwargs.setdefault("optimizer_kwargs", {"fused": True})
        super().__init__(policy, env, policy_kwargs=policy_kwargs, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        _check_flat(self)
        self._steps = fused_steps(self)
        self._bind()

    def _bind(self) -> None:
        """Bind the tensors the update reads once: attribute reads of modules and parameter lists
        and the transposed views cost more per call than the arithmetic they lead to. Runs after
        :func:`fused_steps`, which moves the parameters into flat buffers."""
        bind_critic_pair(self)
        self._actor_layers = self.policy.bound_actor()
        obs_dim = int(self.observation_space.shape[0])
        # the actor loss needs dQ/d(action) only: the action columns of the first layer
        self._critic_action_t = [self._critic_t[0][:, :, obs_dim:], *self._critic_t[1:]]

    def _sample_action(self, learning_starts: int, action_noise=None, n_envs: int = 1
                       ) -> tuple[np.ndarray, np.ndarray]:
        """SB3's, with one conversion where SB3 makes three: the policy's squashed sample is the
        buffer's action as it is (SB3 scales it to the action space's bounds, back to [-1, 1]
        for the buffer, and to the bounds again for the env); the warmup's uniform actions in
        one draw (:func:`warmup_actions`); the same random draws. Then the deterministic rows
        (:class:`DeterministicRows`)."""
        if action_noise is None and self.num_timesteps < learning_starts and uniform_box(
                self.action_space):
            buffer_action = self.policy.scale_action(warmup_actions(self.action_space, n_envs))
            action = self.policy.unscale_action(buffer_action)  # SB3's round trip, as SB3 does
        elif (self.num_timesteps < learning_starts or action_noise is not None
                or not is_flat_batch(self._last_obs, self.observation_space)):
            action, buffer_action = super()._sample_action(learning_starts, action_noise, n_envs)
        else:
            buffer_action = self.policy.sample_squashed_batch(self._last_obs)
            action = self.policy.unscale_action(buffer_action)
        return self._deterministic_rows(action, buffer_action, learning_starts)

    def _critic_pass(self, layers, obs: torch.Tensor, actions: torch.Tensor):
        return stacked_forward(*layers, torch.cat([obs, actions], dim=1), self.critic.n_critics)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        begin_train(self)
        with torch.no_grad():  # one context for every step (the passes need no autograd)
            self._train_steps(gradient_steps, batch_size)
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")

    def _train_steps(self, gradient_steps: int, batch_size: int) -> None:
        metrics = self.train_metrics
        steps, critic, target = self._steps, self._critic_layers, self._target_layers
        learn_ent = self.ent_coef_optimizer is not None
        for gradient_step in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            discounts = data.discounts if data.discounts is not None else self.gamma
            n = len(data.observations)
            # one actor pass for the sampled and the next states (the same actor parameters)
            actor = _ActorPass(self._actor_layers, torch.cat([data.observations,
                                                              data.next_observations]))
            log_prob = actor.log_prob[:n].reshape(-1, 1)

            if learn_ent:
                ent_coef = torch.exp(self.log_ent_coef.detach())
                # d/d(log α) of SB3's -(log α · (log π + target)).mean()
                ent_grad = torch.sub(-self.target_entropy, log_prob.mean()).reshape(1)
                steps["ent_coef"].step([ent_grad])
            else:
                ent_coef = ent_grad = self.ent_coef_tensor

            next_q, _ = self._critic_pass(target, data.next_observations, actor.action[n:])
            next_q = torch.addcmul(next_q.min(dim=0).values, ent_coef,
                                   actor.log_prob[n:].reshape(-1, 1), value=-1.0)
            if isinstance(discounts, float):
                target_q = torch.addcmul(data.rewards, 1 - data.dones, next_q, value=discounts)
            else:
                target_q = data.rewards + (1 - data.dones) * discounts * next_q

            # SB3: 0.5 * sum over critics of mse(current_q, target_q); the gradient of
            # the mean over the batch is error / n
            current_q, inputs = self._critic_pass(critic, data.observations, data.actions)
            error = torch.sub(current_q, target_q).div_(n)
            steps["critic"].step(stacked_backward(*critic, inputs, error,
                                                  weights_t=self._critic_t,
                                                  out=steps["critic"].grads)[0])

            # the actor loss reads the critics as updated, without their gradients
            q_pi, inputs = self._critic_pass(critic, data.observations, actor.action[:n])
            min_q, which = q_pi.min(dim=0)
            grad_q = torch.zeros_like(q_pi).scatter_(0, which.unsqueeze(0), -1.0 / n)
            _, grad_action = stacked_backward(*critic, inputs, grad_q, weight_grads=False,
                                              input_grad=True,
                                              weights_t=self._critic_action_t)
            steps["actor"].step(actor.backward(n, grad_action, ent_coef / n,
                                               out=steps["actor"].grads))
            metrics.defer(_sac_metrics if learn_ent else _sac_metrics_fixed_ent,
                          ent_coef, ent_grad, error, log_prob, min_q)

            if gradient_step % self.target_update_interval == 0:
                self._target_flat.lerp_(self._online_flat, self.tau)


def _sac_metrics_fixed_ent(ent_coef, ent_grad, error, log_prob, min_q
                           ) -> dict[str, torch.Tensor]:
    """SB3's SAC losses per step from :meth:`FastSAC.train`'s tensors stacked over K steps:
    ``error`` (K, n_critics, B, 1) is (Q - target) / B, ``log_prob`` and ``min_q`` (K, B, 1)."""
    rows = error.shape[2]
    return {"train/ent_coef": ent_coef.reshape(-1),
            "train/critic_loss": 0.5 * (error * rows).square().mean(dim=(2, 3)).sum(dim=1),
            "train/actor_loss": (ent_coef.reshape(-1, 1, 1) * log_prob - min_q).mean(dim=(1, 2))}


def _sac_metrics(ent_coef, ent_grad, error, log_prob, min_q) -> dict[str, torch.Tensor]:
    """:func:`_sac_metrics_fixed_ent` and the entropy coefficient's loss, SB3's
    ``-(log α · (log π + target)).mean()`` = log α · ``ent_grad``."""
    return {"train/ent_coef_loss": torch.log(ent_coef).reshape(-1) * ent_grad.reshape(-1),
            **_sac_metrics_fixed_ent(ent_coef, ent_grad, error, log_prob, min_q)}


def same_start(fast: FastSAC, reference: SAC) -> None:
    """Give ``fast`` exactly the actor, critics and entropy coefficient of an SB3 ``reference``."""
    fast.actor.load_state_dict(reference.actor.state_dict())
    fast.critic.load_from_sb3(reference.critic)
    fast.critic_target.load_from_sb3(reference.critic_target)
    if reference.log_ent_coef is not None:
        with torch.no_grad():
            fast.log_ent_coef.copy_(reference.log_ent_coef)
