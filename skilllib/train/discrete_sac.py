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
from stable_baselines3.common.torch_layers import (
    BaseFeaturesExtractor,
    FlattenExtractor,
    create_mlp,
)
from stable_baselines3.common.utils import polyak_update
from torch import nn

from skilllib.train.metrics import LogAtDump
from skilllib.train.sac import DeterministicRows

__all__ = ["DiscreteActor", "DiscreteCritic", "DiscreteSAC", "DiscreteSACPolicy"]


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


class DiscreteSAC(DeterministicRows, LogAtDump, OffPolicyAlgorithm):
    """Soft Actor-Critic for ``Discrete`` action spaces, with autograd and ``torch.optim`` (the
    reference; :class:`skilllib.train.fast.discrete_sac.FastDiscreteSAC` is its fast twin).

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

    def _sample_action(self, learning_starts: int, action_noise=None, n_envs: int = 1
                       ) -> tuple[np.ndarray, np.ndarray]:
        """SB3's, then the deterministic rows (:class:`DeterministicRows`)."""
        return self._deterministic_rows(*super()._sample_action(learning_starts, action_noise,
                                                                n_envs), learning_starts)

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
