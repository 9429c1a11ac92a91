"""One skill trainer for LTS and DIAYN over stable-baselines3 SAC (Box) or discrete SAC.

DIAYN is LTS with ``p_transition = 0``: one code path, two configurations. The rollout loop and
the SAC update are SB3's; the skill-specific parts enter through the skill-conditioning
observation wrapper (latent sampling) and the replay buffer's batch hook
(:class:`skilllib.train.objective.SkillObjective`: discriminator, relabelling, reward).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv

from skilllib.envs import SkillObservationWrapper, make_env
from skilllib.errors import InvalidInputError
from skilllib.seeding import seed_everything
from skilllib.train.checkpoint import load_checkpoint, save_checkpoint, saved_sac_impl
from skilllib.train.config import CONFIG_FILE, SkillConfig
from skilllib.train.discriminator import Discriminator
from skilllib.train.impl import resolve_sac_impl, sac_class
from skilllib.train.metrics import folderless_logger
from skilllib.train.objective import SkillObjective, SkillReplayBuffer

__all__ = ["SkillTrainer", "SkillVecEnv", "bounds_normalisation",
           "make_skill_vec_env"]

#: (implementation, discrete action space) -> the SAC class the trainer runs


CHECKPOINT_DIR = "checkpoint"
METRICS_FILE = "metrics.json"


def bounds_normalisation(space: spaces.Box, dims: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """``(shift, scale)`` mapping each dim's finite bounds to [-1, 1]; unbounded dims kept."""
    low, high = space.low[dims].astype(np.float64), space.high[dims].astype(np.float64)
    finite = np.isfinite(low) & np.isfinite(high) & (high > low)
    shift = np.where(finite, (high + low) / 2, 0.0)
    scale = np.where(finite, (high - low) / 2, 1.0)
    return shift, scale


class SkillVecEnv(DummyVecEnv):
    """SB3's ``DummyVecEnv``, stepping the same way, without its deep copy of the step infos.

    Each env's ``step`` returns a fresh info dict and the vec env only ever replaces its
    entries, so a new list of the same dicts is as safe as SB3's ``deepcopy`` (about a tenth of
    a millisecond per step of four HalfCheetahs, recursing into every info value).
    """

    def step_wait(self):
        for env_idx in range(self.num_envs):
            obs, self.buf_rews[env_idx], terminated, truncated, self.buf_infos[env_idx] = (
                self.envs[env_idx].step(self.actions[env_idx]))
            self.buf_dones[env_idx] = terminated or truncated
            self.buf_infos[env_idx]["TimeLimit.truncated"] = truncated and not terminated
            if self.buf_dones[env_idx]:
                self.buf_infos[env_idx]["terminal_observation"] = obs
                obs, self.reset_infos[env_idx] = self.envs[env_idx].reset()
            self._save_obs(env_idx, obs)
        return (self._obs_from_buf(), np.copy(self.buf_rews), np.copy(self.buf_dones),
                list(self.buf_infos))


def make_skill_vec_env(config: SkillConfig, vec_env_cls: type[DummyVecEnv] = SkillVecEnv
                       ) -> DummyVecEnv:
    """``n_envs`` copies of the config's env, skill-conditioned and monitored, in a
    :class:`SkillVecEnv` (or ``vec_env_cls``, e.g. SB3's own ``DummyVecEnv``)."""

    def factory() -> Monitor:
        env = make_env(config.env_spec)
        env = SkillObservationWrapper(
            env, config.n_skills, config.effective_p_transition, config.train_mixes
        )
        return Monitor(env)

    return vec_env_cls([factory] * config.n_envs)


class SkillTrainer:
    """Trains N primitive skills (and, for LTS, the transitions between them) without reward.

    ``run_dir`` receives ``config.json``, TensorBoard logs under ``tb/``, a resumable checkpoint
    (state dicts, replay buffer as ``.npz``, JSON; never pickle) and ``metrics.json``.
    """

    def __init__(self, config: SkillConfig, run_dir: str | Path | None = None, verbose: int = 0):
        self.config = config
        self.run_dir = None if run_dir is None else Path(run_dir)
        self.timing: dict[str, float] = {}
        seed_everything(config.seed)
        self.env = make_skill_vec_env(config)
        self.obs_dim = int(self.env.observation_space.shape[0]) - config.n_skills
        discrete = isinstance(self.env.action_space, spaces.Discrete)
        #: the SAC implementation this trainer runs: "fast" or "reference" (``sac_impl`` resolved)
        self.sac_impl = resolve_sac_impl(config.sac_impl)
        algo_cls = sac_class(self.sac_impl, discrete)
        extra = {"target_entropy_ratio": config.target_entropy_ratio} if discrete else {}
        tb = None
        if self.run_dir is not None and config.tensorboard:
            tb = str(self.run_dir / "tb")
        self.model: OffPolicyAlgorithm = algo_cls(
            "MlpPolicy",
            self.env,
            learning_rate=config.learning_rate,
            buffer_size=config.buffer_size,
            learning_starts=config.learning_starts,
            batch_size=config.batch_size,
            tau=config.tau,
            gamma=config.gamma,
            train_freq=config.train_freq,
            gradient_steps=config.gradient_steps,
            replay_buffer_class=SkillReplayBuffer,
            policy_kwargs={"net_arch": [config.net_hidden] * config.layers},
            tensorboard_log=tb,
            verbose=verbose,
            seed=config.seed,
            device="cpu",
            ent_coef=config.sac_ent_coef,
            **extra,
        )
        self.model.deterministic_envs = config.deterministic_envs
        self.discriminator = Discriminator(
            self.obs_dim,
            config.n_skills,
            hidden=config.disc_net_hidden,
            layers=config.disc_layers,
            input_dims=self.disc_dims,
        )
        if config.disc_norm == "bounds":
            self.discriminator.set_normalisation(*bounds_normalisation(
                self.env.envs[0].unwrapped.observation_space, self.disc_dims))
        self.objective = SkillObjective(
            self.discriminator,
            self.model.replay_buffer,
            n_skills=config.n_skills,
            p_transition=config.effective_p_transition,
            mixes=config.train_mixes,
            alpha=config.alpha,
            reward=config.reward,
            relabel_fraction=config.relabel_fraction,
            disc_updates=config.disc_updates,
            disc_lr=config.disc_lr,
            primitive_only=config.disc_primitive_only,
            seed=config.seed,
            fit_normalisation=config.disc_norm == "warmup",
            reward_shift=config.reward_shift,
            reward_scale=config.reward_scale,
            input_noise=config.disc_noise,
            noise_scale=self._noise_ramp if config.disc_noise_ramp else None,
            mixup=config.disc_mixup,
            still_below=config.disc_still,
            still_penalty=config.disc_still_penalty,
            still_steps=config.disc_still_steps,
            fast=self.sac_impl == "fast",
        )
        self.model.replay_buffer.batch_hook = self.objective
        if config.latent_smoothness:
            from skilllib.train.smoothness import LatentSmoothness

            if discrete or self.sac_impl != "fast":
                raise InvalidInputError(f"latent_smoothness runs on the fast SAC over a Box action "
                                        f"space; this run has {'a discrete' if discrete else 'a Box'} "
                                        f"action space and the {self.sac_impl} SAC")
            self.model.actor_penalty = LatentSmoothness(config.latent_smoothness,
                                                        config.n_skills, self.obs_dim,
                                                        record=self.objective._defer)
        if tb is None:
            self.model.set_logger(folderless_logger(verbose))

    def _noise_ramp(self) -> float:
        """The discriminator noise's share of disc_noise now: linear over the ramp's steps."""
        ramp = self.config.disc_noise_ramp * self.config.total_steps
        return min(1.0, self.model.num_timesteps / ramp)

    @property
    def disc_dims(self) -> list[int]:
        """The observation dims the discriminator sees: the config's, else the env's default."""
        dims = self.config.env_spec.disc_dims
        return list(range(self.obs_dim)) if dims is None else list(dims)

    @property
    def metrics(self) -> dict[str, float]:
        """``train/*``: the objective's metrics averaged over all of training (a resume keeps
        their sums); ``time/*``: the last ``train()`` call's wall time and the step count."""
        return {**self.objective.totals.means(), **self.timing}

    @property
    def num_timesteps(self) -> int:
        """Environment steps taken so far, over all envs."""
        return int(self.model.num_timesteps)

    def train(self, steps: int | None = None, progress_bar: bool = False, callback=None) -> dict:
        """Train until ``steps`` env steps in total (default: the config's ``total_steps``).

        Saves a checkpoint every ``checkpoint_every`` steps and at the end when the trainer has a
        run folder. Returns the latest metrics.
        """
        target = self.config.total_steps if steps is None else int(steps)
        if target <= 0:
            raise InvalidInputError(f"steps must be > 0, got {steps!r}")
        # chunks are whole collection rounds, so chunked training equals one uninterrupted run
        round_size = self.config.n_envs * self.config.train_freq
        every = self.config.checkpoint_every if self.run_dir is not None else 0
        start = time.perf_counter()
        while self.num_timesteps < target:
            chunk = target - self.num_timesteps
            if every:
                chunk = min(chunk, max(round_size, every // round_size * round_size))
            self.model.learn(
                chunk,
                callback=callback,
                reset_num_timesteps=False,
                progress_bar=progress_bar,
                tb_log_name=self.config.algorithm,
            )
            if self.run_dir is not None:
                self.save()
        self.timing["time/train_seconds"] = time.perf_counter() - start
        self.timing["time/total_timesteps"] = float(self.num_timesteps)
        if self.run_dir is not None:
            (self.run_dir / METRICS_FILE).write_text(json.dumps(self.metrics, indent=2))
        return dict(self.metrics)

    def save(self, run_dir: str | Path | None = None) -> Path:
        """Write ``config.json`` and a resumable checkpoint; returns the run folder."""
        out = Path(run_dir) if run_dir is not None else self.run_dir
        if out is None:
            raise InvalidInputError("no run folder: pass run_dir to save() or to the trainer")
        out.mkdir(parents=True, exist_ok=True)
        (out / CONFIG_FILE).write_text(self.config.to_json())
        save_checkpoint(self, out / CHECKPOINT_DIR)
        return out

    @classmethod
    def resume(cls, run_dir: str | Path, verbose: int = 0, **overrides: Any) -> SkillTrainer:
        """Rebuild a trainer from its run folder, exactly where its checkpoint left off.

        ``overrides`` may change fields that do not alter the networks (``total_steps``,
        ``checkpoint_every``, ``tensorboard``), and ``sac_impl``. A run resumes under the SAC
        implementation that wrote its checkpoint (so ``auto`` cannot resolve differently on
        another machine); the other one is refused, its critic being stored differently, and a
        fast checkpoint on a torch without the fast kernels says so (resume it, or export it,
        where the fast path runs).
        """
        run_dir = Path(run_dir)
        config_path = run_dir / CONFIG_FILE
        if not config_path.is_file():
            raise FileNotFoundError(f"no {CONFIG_FILE} in run folder {run_dir}")
        data = json.loads(config_path.read_text())
        allowed = {"total_steps", "checkpoint_every", "tensorboard", "sac_impl"}
        bad = sorted(set(overrides) - allowed)
        if bad:
            raise InvalidInputError(f"cannot override {', '.join(bad)} on resume")
        saved = saved_sac_impl(run_dir / CHECKPOINT_DIR)
        asked = overrides.pop("sac_impl", saved or data.get("sac_impl", "auto"))
        if saved is not None and asked not in (saved, "auto"):
            raise InvalidInputError(
                f"{run_dir}: its checkpoint was written by the {saved} SAC and cannot resume "
                f"under the {asked} one (their critics are stored differently); resume with "
                f"--sac-impl {saved}")
        data.update(overrides, sac_impl=saved or asked)
        if data["sac_impl"] == "fast":
            from skilllib.train.impl import kernels_ok

            ok, reason = kernels_ok()
            if not ok:
                raise InvalidInputError(
                    f"{run_dir}: its checkpoint was written by the fast SAC, which this torch "
                    f"{torch.__version__} cannot run ({reason}); resume or export it where the "
                    f"fast path runs (torch==2.13.0)")
        trainer = cls(SkillConfig.from_dict(data), run_dir=run_dir, verbose=verbose)
        load_checkpoint(trainer, run_dir / CHECKPOINT_DIR)
        return trainer

    def predict(self, obs: np.ndarray, z: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """The policy's action for a batch of base observations (B, obs_dim) and latents (B, N)."""
        x = np.concatenate([np.asarray(obs, np.float32), np.asarray(z, np.float32)], axis=-1)
        action, _ = self.model.predict(x, deterministic=deterministic)
        return action

    def discriminate(self, obs: np.ndarray) -> np.ndarray:
        """``log q_φ(ω | s)`` (B, N) for base observations (B, obs_dim)."""
        with torch.no_grad():
            return self.discriminator(torch.as_tensor(np.asarray(obs, np.float32))).numpy()
