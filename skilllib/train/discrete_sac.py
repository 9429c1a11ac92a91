"""Discrete-action SAC (Christodoulou 2019) in stable-baselines3's structure.

The policy mirrors ``stable_baselines3.sac.policies`` (actor, twin critics, target critics,
``make_actor`` / ``make_critic``) and the algorithm mirrors ``stable_baselines3.sac.SAC``; the
rollout loop is SB3's ``OffPolicyAlgorithm``. With a categorical policy the expectations over
actions are exact: ``V(s) = Σ_a π(a|s) (min_i Q_i(s, a) - α log π(a|s))``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BaseModel, BasePolicy
from stable_baselines3.common.torch_layers import (  # noqa: I001
    BaseFeaturesExtractor,
    FlattenExtractor,
    create_mlp,
)
from stable_baselines3.common.utils import polyak_update
from torch import from_numpy as torch_from_numpy
from torch import nn

from skilllib.train.grads import (
    linear_stack_backward,
    linear_stack_forward,
    linears,
    stacked_backward,
    stacked_forward,
    stacked_mlp,
    stacked_parameters,
)
from skilllib.train.metrics import LogAtDump
from skilllib.train.sac import (
    DeterministicRows,
    begin_train,
    bind_critic_pair,
    fused_steps,
    is_flat_batch,
    set_training_mode_fast,
)

__all__ = ["DiscreteActor", "DiscreteCritic", "DiscreteSAC", "DiscreteSACPolicy",
           "FastDiscreteSAC", "FastDiscreteSACPolicy", "StackedDiscreteCritic"]


class DiscreteActor(BasePolicy):
    """Categorical policy ``π(a | s)`` over ``n`` actions."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
    ):
        super().__init__(
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
        )
        self.net_arch = net_arch
        self.features_dim = features_dim
        self.activation_fn = activation_fn
        self.logits_net = nn.Sequential(
            *create_mlp(features_dim, int(action_space.n), net_arch, activation_fn)
        )

    def logits(self, obs: th.Tensor) -> th.Tensor:
        return self.logits_net(self.extract_features(obs, self.features_extractor))

    def action_probs(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """Action probabilities and their logs, each (B, n)."""
        log_probs = th.log_softmax(self.logits(obs), dim=-1)
        return log_probs.exp(), log_probs

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)

    def _predict(self, observation: th.Tensor, deterministic: bool = False) -> th.Tensor:
        logits = self.logits(observation)
        if deterministic:
            return logits.argmax(dim=-1)
        return th.distributions.Categorical(logits=logits).sample()


class DiscreteCritic(BaseModel):
    """``n_critics`` Q-networks, each mapping a state to the values of all actions."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        n_critics: int = 2,
    ):
        super().__init__(
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
        )
        self.n_critics = n_critics
        self.q_networks = nn.ModuleList(
            nn.Sequential(*create_mlp(features_dim, int(action_space.n), net_arch, activation_fn))
            for _ in range(n_critics)
        )

    def forward(self, obs: th.Tensor) -> tuple[th.Tensor, ...]:
        features = self.extract_features(obs, self.features_extractor)
        return tuple(q(features) for q in self.q_networks)


class DiscreteSACPolicy(BasePolicy):
    """Actor and critics for discrete SAC, as ``stable_baselines3.sac.policies.SACPolicy``."""

    actor: DiscreteActor
    critic: DiscreteCritic
    critic_target: DiscreteCritic

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        lr_schedule,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        n_critics: int = 2,
    ):
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class,
            features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            normalize_images=normalize_images,
        )
        self.net_arch = [256, 256] if net_arch is None else list(net_arch)
        self.activation_fn = activation_fn
        self.n_critics = n_critics
        self._build(lr_schedule)

    def _make(self, cls, **extra):
        extractor = self.make_features_extractor()
        return cls(
            self.observation_space,
            self.action_space,
            net_arch=self.net_arch,
            features_extractor=extractor,
            features_dim=extractor.features_dim,
            activation_fn=self.activation_fn,
            normalize_images=self.normalize_images,
            **extra,
        ).to(self.device)

    def make_actor(self) -> DiscreteActor:
        return self._make(DiscreteActor)

    def make_critic(self) -> DiscreteCritic:
        return self._make(DiscreteCritic, n_critics=self.n_critics)

    def _build(self, lr_schedule) -> None:
        self.actor = self.make_actor()
        self.actor.optimizer = self.optimizer_class(
            self.actor.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )
        self.critic = self.make_critic()
        self.critic.optimizer = self.optimizer_class(
            self.critic.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )
        self.critic_target = self.make_critic()
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.set_training_mode(False)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            n_critics=self.n_critics,
            lr_schedule=self._dummy_schedule,
        )
        return data

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)

    def _predict(self, observation: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self.actor(observation, deterministic)

    def set_training_mode(self, mode: bool) -> None:
        self.actor.set_training_mode(mode)
        self.critic.set_training_mode(mode)
        self.training = mode


class DiscreteSAC(OffPolicyAlgorithm):
    """Soft Actor-Critic for ``Discrete`` action spaces.

    ``target_entropy="auto"`` is ``target_entropy_ratio · log |A|`` (the maximum entropy scaled).
    """

    policy_aliases = {"MlpPolicy": DiscreteSACPolicy}  # noqa: RUF012
    policy: DiscreteSACPolicy

    def __init__(
        self,
        policy: str | type[DiscreteSACPolicy],
        env,
        learning_rate: float = 3e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int = 1,
        gradient_steps: int = 1,
        replay_buffer_class=None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        ent_coef: str | float = "auto",
        target_entropy: str | float = "auto",
        target_entropy_ratio: float = 0.5,
        target_update_interval: int = 1,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: str = "auto",
        _init_setup_model: bool = True,
    ):
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            gamma,
            train_freq,
            gradient_steps,
            action_noise=None,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            supported_action_spaces=(spaces.Discrete,),
            support_multi_env=True,
            sde_support=False,
        )
        self.ent_coef = ent_coef
        self.target_entropy = target_entropy
        self.target_entropy_ratio = target_entropy_ratio
        self.target_update_interval = target_update_interval
        self.log_ent_coef: th.Tensor | None = None
        self.ent_coef_optimizer: th.optim.Adam | None = None
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        super()._setup_model()
        self.actor = self.policy.actor
        self.critic = self.policy.critic
        self.critic_target = self.policy.critic_target
        if self.target_entropy == "auto":
            self.target_entropy = float(self.target_entropy_ratio * np.log(self.action_space.n))
        else:
            self.target_entropy = float(self.target_entropy)
        if isinstance(self.ent_coef, str) and self.ent_coef.startswith("auto"):
            init = float(self.ent_coef.split("_")[1]) if "_" in self.ent_coef else 1.0
            self.log_ent_coef = th.log(th.ones(1, device=self.device) * init).requires_grad_(True)
            self.ent_coef_optimizer = th.optim.Adam([self.log_ent_coef], lr=self.lr_schedule(1))
        else:
            self.ent_coef_tensor = th.tensor(float(self.ent_coef), device=self.device)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers.append(self.ent_coef_optimizer)
        self._update_learning_rate(optimizers)

        ent_coefs, ent_coef_losses, actor_losses, critic_losses = [], [], [], []
        for gradient_step in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            discounts = data.discounts if data.discounts is not None else self.gamma
            probs, log_probs = self.actor.action_probs(data.observations)
            entropy = -(probs * log_probs).sum(dim=1, keepdim=True)

            if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                ent_coef = th.exp(self.log_ent_coef.detach())
                # raise α when the policy's entropy falls below the target, lower it above
                ent_coef_loss = (self.log_ent_coef * (entropy - self.target_entropy).detach()).mean()
                ent_coef_losses.append(ent_coef_loss.item())
                self.ent_coef_optimizer.zero_grad()
                ent_coef_loss.backward()
                self.ent_coef_optimizer.step()
            else:
                ent_coef = self.ent_coef_tensor
            ent_coefs.append(ent_coef.item())

            with th.no_grad():
                next_probs, next_log_probs = self.actor.action_probs(data.next_observations)
                next_q = th.min(th.stack(self.critic_target(data.next_observations)), dim=0).values
                next_v = (next_probs * (next_q - ent_coef * next_log_probs)).sum(dim=1, keepdim=True)
                target_q = data.rewards + (1 - data.dones) * discounts * next_v

            actions = data.actions.long().reshape(-1, 1)
            current_q = [q.gather(1, actions) for q in self.critic(data.observations)]
            critic_loss = 0.5 * sum(F.mse_loss(q, target_q) for q in current_q)
            critic_losses.append(critic_loss.item())
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()

            with th.no_grad():
                min_q = th.min(th.stack(self.critic(data.observations)), dim=0).values
            actor_loss = (probs * (ent_coef * log_probs - min_q)).sum(dim=1).mean()
            actor_losses.append(actor_loss.item())
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()

            if gradient_step % self.target_update_interval == 0:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/ent_coef", np.mean(ent_coefs))
        self.logger.record("train/actor_loss", np.mean(actor_losses))
        self.logger.record("train/critic_loss", np.mean(critic_losses))
        if ent_coef_losses:
            self.logger.record("train/ent_coef_loss", np.mean(ent_coef_losses))

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "actor", "critic", "critic_target"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts = ["policy", "actor.optimizer", "critic.optimizer"]
        if self.ent_coef_optimizer is not None:
            return [*state_dicts, "ent_coef_optimizer"], ["log_ent_coef"]
        return state_dicts, ["ent_coef_tensor"]


class StackedDiscreteCritic(BaseModel):
    """``n_critics`` discrete Q-networks as stacked weights (n_critics, in, out) per layer.

    ``forward`` returns the tuple of (B, n) that :class:`DiscreteCritic` returns.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        n_critics: int = 2,
    ):
        super().__init__(observation_space, action_space, features_extractor=features_extractor,
                         normalize_images=normalize_images)
        if activation_fn is not nn.ReLU:
            raise ValueError(f"StackedDiscreteCritic supports ReLU, got {activation_fn}")
        self.n_critics = int(n_critics)
        sizes = [features_dim, *net_arch, int(action_space.n)]
        self.weights, self.biases = stacked_parameters(sizes, self.n_critics)

    def forward(self, obs: th.Tensor) -> tuple[th.Tensor, ...]:
        features = self.extract_features(obs, self.features_extractor)
        q = stacked_mlp(list(self.weights), list(self.biases), features, self.n_critics)
        return tuple(q.unbind(0))

    @th.no_grad()
    def load_from(self, critic: DiscreteCritic) -> StackedDiscreteCritic:
        """Copy the weights of a :class:`DiscreteCritic` into this one."""
        for c, q_net in enumerate(critic.q_networks):
            for layer, linear in enumerate(linears(q_net)):
                self.weights[layer][c].copy_(linear.weight.T)
                self.biases[layer][c, 0].copy_(linear.bias)
        return self


class FastDiscreteSACPolicy(DiscreteSACPolicy):
    """:class:`DiscreteSACPolicy` with stacked twin critics."""

    def set_training_mode(self, mode: bool) -> None:
        set_training_mode_fast(self, mode, super().set_training_mode)

    def make_critic(self) -> StackedDiscreteCritic:
        return self._make(StackedDiscreteCritic, n_critics=self.n_critics)

    def _predict(self, observation: th.Tensor, deterministic: bool = False) -> th.Tensor:
        with th.inference_mode():
            logits = self.actor.logits(observation)
            if deterministic:
                return logits.argmax(dim=-1)
            # inverse-CDF draw from the categorical: one uniform per row
            probs = th.softmax(logits, dim=-1)
            u = th.rand(len(probs), 1, dtype=probs.dtype)
            return (probs.cumsum(dim=-1) < u).sum(dim=-1).clamp(max=probs.shape[-1] - 1)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        """``predict``; a float32 batch (B, obs_dim) goes through without conversions."""
        if not is_flat_batch(observation, self.observation_space):
            return super().predict(observation, state, episode_start, deterministic)
        return self._predict(torch_from_numpy(observation), deterministic).numpy(), state


class FastDiscreteSAC(DeterministicRows, LogAtDump, DiscreteSAC):
    """:class:`DiscreteSAC` with the update written as :class:`skilllib.train.sac.FastSAC`'s:
    stacked critics, hand-written gradients written into the fused Adam steps' flat buffers,
    one ``lerp_`` for the flat target pair, tensors bound once, losses deferred and logged when
    SB3 dumps its logs. The same mathematics and the same logged losses (tests/test_sac.py)."""

    policy_aliases = {"MlpPolicy": FastDiscreteSACPolicy}  # noqa: RUF012
    policy: FastDiscreteSACPolicy

    def __init__(self, policy="MlpPolicy", env=None, **kwargs: Any):
        policy_kwargs = dict(kwargs.pop("policy_kwargs", None) or {})
        policy_kwargs.setdefault("optimizer_kwargs", {"fused": True})
        super().__init__(policy, env, policy_kwargs=policy_kwargs, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        if not isinstance(self.actor.features_extractor, FlattenExtractor):
            raise TypeError("FastDiscreteSAC needs SB3's FlattenExtractor")
        self._steps = fused_steps(self)  # moves the parameters into flat buffers: bind after
        self._actor_layers = linears(self.actor.logits_net)
        bind_critic_pair(self)

    def _sample_action(self, learning_starts: int, action_noise=None, n_envs: int = 1
                       ) -> tuple[np.ndarray, np.ndarray]:
        """SB3's, then the deterministic rows (:class:`DeterministicRows`)."""
        return self._deterministic_rows(*super()._sample_action(learning_starts, action_noise,
                                                                n_envs), learning_starts)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        begin_train(self)
        metrics = self.train_metrics
        steps, n_critics = self._steps, self.critic.n_critics
        critic, target, layers = self._critic_layers, self._target_layers, self._actor_layers
        learn_ent = self.ent_coef_optimizer is not None
        with th.no_grad():
            for gradient_step in range(gradient_steps):
                data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
                discounts = data.discounts if data.discounts is not None else self.gamma
                n = len(data.observations)
                logits, inputs = linear_stack_forward(
                    layers, th.cat([data.observations, data.next_observations]),
                    relu_last=False)
                log_probs_all = th.log_softmax(logits, dim=-1)
                probs_all = log_probs_all.exp()
                probs, log_probs = probs_all[:n], log_probs_all[:n]
                entropy = -(probs * log_probs).sum(dim=1, keepdim=True)

                if learn_ent:
                    ent_coef = th.exp(self.log_ent_coef.detach())
                    # d/d(log α) of (log α · (H - target)).mean()
                    ent_grad = th.sub(entropy.mean(), self.target_entropy).reshape(1)
                    steps["ent_coef"].step([ent_grad])
                else:
                    ent_coef = ent_grad = self.ent_coef_tensor

                next_q = stacked_forward(*target, data.next_observations, n_critics)[0]
                next_q = next_q.min(dim=0).values
                next_probs, next_log_probs = probs_all[n:], log_probs_all[n:]
                next_v = (next_probs * (next_q - ent_coef * next_log_probs)).sum(dim=1,
                                                                                 keepdim=True)
                target_q = data.rewards + (1 - data.dones) * discounts * next_v

                actions = data.actions.long().reshape(1, -1, 1).expand(n_critics, -1, -1)
                q_all, critic_inputs = stacked_forward(*critic, data.observations, n_critics)
                error = q_all.gather(2, actions) - target_q
                grad_q = th.zeros_like(q_all).scatter_(2, actions, error / n)
                steps["critic"].step(stacked_backward(*critic, critic_inputs, grad_q,
                                                      weights_t=self._critic_t,
                                                      out=steps["critic"].grads)[0])

                min_q = stacked_forward(*critic, data.observations, n_critics)[0]
                min_q = min_q.min(dim=0).values
                f = ent_coef * log_probs - min_q
                expected_f = (probs * f).sum(dim=1, keepdim=True)  # the actor loss per row
                # d/dlogits of Σ_a p_a (α log p_a - m_a): p ⊙ (f - Σ p f)
                grad_logits = probs * (f - expected_f) / n
                steps["actor"].step(linear_stack_backward(layers, inputs, logits, grad_logits,
                                                          relu_last=False, rows=n,
                                                          out=steps["actor"].grads)[0])
                metrics.defer(_discrete_metrics if learn_ent else _discrete_metrics_fixed_ent,
                              ent_coef, ent_grad, error, expected_f)

                if gradient_step % self.target_update_interval == 0:
                    self._target_flat.lerp_(self._online_flat, self.tau)

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")


def _discrete_metrics_fixed_ent(ent_coef, ent_grad, error, expected_f
                                ) -> dict[str, th.Tensor]:
    """The discrete SAC's losses per step from :meth:`FastDiscreteSAC.train`'s tensors stacked
    over K steps: ``error`` (K, n_critics, B, 1) is Q - target, ``expected_f`` (K, B, 1) the
    actor loss of each row, Σ_a p_a (α log p_a - min Q_a)."""
    return {"train/ent_coef": ent_coef.reshape(-1),
            "train/critic_loss": 0.5 * error.square().mean(dim=(2, 3)).sum(dim=1),
            "train/actor_loss": expected_f.mean(dim=(1, 2))}


def _discrete_metrics(ent_coef, ent_grad, error, expected_f) -> dict[str, th.Tensor]:
    """:func:`_discrete_metrics_fixed_ent` and the entropy coefficient's loss,
    ``(log α · (H - target)).mean()`` = log α · ``ent_grad``."""
    return {"train/ent_coef_loss": th.log(ent_coef).reshape(-1) * ent_grad.reshape(-1),
            **_discrete_metrics_fixed_ent(ent_coef, ent_grad, error, expected_f)}
