"""The skill trainer's configuration: one frozen dataclass, each field documented for ``--help``."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import itertools
import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from skilllib.envs import EnvSpec, env_spec, probe_spaces
from skilllib.errors import InvalidInputError
from skilllib.latents import validate_mixes
from skilllib.train.rewards import REWARDS

__all__ = ["ALGORITHMS", "CONFIG_FILE", "SkillConfig", "check_discriminator_settings",
           "default_width", "field_docs", "finite_at_least"]

ALGORITHMS = ("lts", "diayn")
SAC_IMPLS = ("auto", "fast", "reference")  # SkillConfig.sac_impl
DISC_NORMS = ("none", "bounds", "warmup")
CONFIG_FILE = "config.json"  # a run folder's config


@dataclass(frozen=True)
class SkillConfig:
    """Everything that determines a skill-discovery run (LTS or DIAYN)."""

    env: str = field(default="pendulum")
    """a preset (cartpole, mountaincar, mountaincar-continuous, pendulum, halfcheetah) or any
    gymnasium id, e.g. Hopper-v5 or my_pkg.envs:PointMass-v0 (which imports my_pkg.envs)"""
    env_kwargs: dict[str, Any] = field(default_factory=dict, metadata={"cli": "env-kwargs"})
    """keyword arguments of gymnasium.make for the env, a JSON object (e.g.
    {"terminate_when_unhealthy": false}); recorded in the library's env spec"""
    features: tuple[int, ...] = field(default=(), metadata={"cli": "features"})
    """observation dims the judge and the plots read, comma separated (empty: the preset's;
    for another env the discriminator's dims, else the whole observation)"""
    algorithm: str = field(default="lts", metadata={"cli": "algo"})
    """lts (primitives and transitional skills) or diayn (primitives only, p_transition = 0)"""
    n_skills: int = field(default=4, metadata={"cli": "num-skills"})
    """number N of primitive skills"""
    train_mixes: tuple[float, ...] = field(default=(0.25, 0.5, 0.75), metadata={"cli": "mixes"})
    """mixes m in (0, 1) of the transitional latents seen in training, comma separated"""
    total_steps: int = field(default=100_000, metadata={"cli": "steps"})
    """environment steps to train for, over all vectorised envs"""
    seed: int = 0
    """seed of networks, envs, latents and replay sampling"""
    p_transition: float = 0.5
    """probability that an episode's latent is transitional (LTS only; DIAYN uses 0)"""
    alpha: float = 1.0
    """weight α of the latent-entropy compensation H(z) in the reward"""
    reward: str = "kl"
    """intrinsic reward: kl (log N - KL(z || q)) or paper-eq10 (ablation)"""
    reward_shift: float = 0.0
    """a constant added to every intrinsic reward: an alive bonus where an episode can end early
    (a falling CartPole), so that living longer pays; 0 is the paper's reward"""
    reward_scale: float = 1.0
    """a factor on every intrinsic reward (before ``reward_shift``): with a learned entropy
    coefficient it changes the Q scale the entropy target is met at; 1 is the paper's reward"""
    relabel_fraction: float = 0.5
    """share of every sampled batch whose latent is redrawn from p_z (hindsight relabelling)"""
    disc_updates: int = 1
    """discriminator updates per policy gradient step"""
    disc_primitive_only: bool = False
    """train the discriminator on states of primitive (one-hot) latents only"""
    disc_lr: float = 5e-4
    """discriminator learning rate (paper Table 2 dc_lr)"""
    disc_dims: tuple[int, ...] = field(default=(), metadata={"cli": "disc-dims"})
    """observation dims the discriminator sees, comma separated (empty: the env's default, the
    full state); a chosen subset is a prior (DIAYN's x-y prior), a stated deviation"""
    disc_norm: str = "none"
    """discriminator input normalisation: none, bounds (the observation space's finite bounds
    to [-1, 1]) or warmup (mean and std of the states collected before learning starts)"""
    disc_noise: float = 0.0
    """std of Gaussian noise added to the discriminator's (normalised) input in training, in its
    update and in the reward, never in an exported graph: states closer than about this far
    cannot be told apart, so the skills must spread further (0: none, the paper)"""
    disc_noise_ramp: float = 0.0
    """share of total_steps over which that noise rises linearly from 0 to disc_noise (0: the
    whole noise from the first step): the skills part while the discriminator still tells them
    apart, then the growing noise pushes them apart further"""
    disc_mixup: float = 0.0
    """mixup on the discriminator's update: it learns from convex combinations
    ``λ s'_a + (1 - λ) s'_b`` of two rows of the batch, labelled ``λ z_a + (1 - λ) z_b``, with
    ``λ ~ Beta(c, c)`` for this concentration c (Zhang et al. 2018): the posterior between two
    skills' states is their mix, what a transitional latent is paid for (a stated deviation from
    the paper; 0: off, the paper)"""
    disc_still: float = 0.0
    """a transition whose discriminator input (normalised, the dims it sees) changes by less than
    this in every dim carries no skill: the discriminator learns the uniform posterior there and
    the reward is a uniform posterior's (less ``disc_still_penalty``), so holding still pays no
    more than an uninformative state (a stated deviation from the paper, against static skills;
    0: off, the paper)"""
    disc_still_penalty: float = 0.0
    """with ``disc_still``: a still transition's log-posterior is the uniform one's less this, so
    a still primitive is paid -disc_still_penalty instead of 0 (holding still costs)"""
    disc_still_steps: int = 1
    """with ``disc_still``: the change is measured over this many transitions of one episode
    (s' against the state this many steps back), for envs whose state changes little in a step;
    a window that leaves the episode is not still (1: s -> s')"""
    deterministic_envs: int = 0
    """how many of the ``n_envs`` act with the policy's deterministic action (its mean; a
    discrete policy's most likely action) once learning starts, the others sampling: the
    replay buffer, so the discriminator and the still test, then also holds what a skill does
    when it is run, as evaluation runs it (a large fixed entropy's samples can hide a held pose)
    (0: every env samples, SB3's)"""
    latent_smoothness: float = 0.0
    """weight λ of a term on the actor's loss, λ·‖tanh μ(s, z_{i,j,k}) − tanh μ(s, z_{i,j,k+1})‖²
    for neighbouring latents of a transition path (skilllib.train.smoothness; LTS on a Box
    action space with the fast SAC; a method beyond the paper; 0: off, the paper)"""
    ent_coef: str = "auto"
    """SAC entropy coefficient α_SAC: auto (learned to a target entropy, SB3's), auto_X (learned
    from X) or a fixed number such as 0.1"""
    disc_hidden: int = 0
    """discriminator hidden units; 0 means 32 for classic control, 64 for HalfCheetah"""
    disc_layers: int = 3
    """discriminator hidden layers"""
    hidden: int = 0
    """policy and critic hidden units; 0 means 32 for classic control, 64 for HalfCheetah"""
    layers: int = 3
    """policy and critic hidden layers (paper Table 2)"""
    learning_rate: float = 3e-4
    """SAC learning rate of actor, critics and entropy coefficient"""
    batch_size: int = 256
    """minibatch size of SAC and discriminator updates"""
    buffer_size: int = 100_000
    """replay buffer capacity in transitions"""
    learning_starts: int = 1000
    """environment steps of uniform random actions before learning starts"""
    n_envs: int = 4
    """vectorised environments collecting in lockstep"""
    train_freq: int = 1
    """vector-env steps between training phases"""
    gradient_steps: int = 1
    """gradient steps per training phase"""
    gamma: float = 0.99
    """discount factor"""
    target_entropy_ratio: float = 0.5
    """discrete SAC only: the entropy target as a share of the maximum, log |A|"""
    tau: float = 0.005
    """target network soft-update rate"""
    horizon: int = 250
    """episode length in env steps (paper Table 2)"""
    checkpoint_every: int = 0
    """save a resumable checkpoint every this many env steps (0: only at the end)"""
    tensorboard: bool = True
    """write TensorBoard logs under the run folder"""
    sac_impl: str = "auto"
    """SAC update: fast (hand-written gradients, fused Adam), reference (SB3's own SAC, the plain
    discrete SAC) or auto (fast when its torch kernels exist and agree, else reference)"""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _typed(f.name, f.type, getattr(self, f.name)))
        object.__setattr__(self, "env", self.env.strip())
        if self.algorithm not in ALGORITHMS:
            raise InvalidInputError(f"unknown algorithm {self.algorithm!r}; known: lts, diayn")
        if self.reward not in REWARDS:
            raise InvalidInputError(f"unknown reward {self.reward!r}; known: {', '.join(REWARDS)}")
        object.__setattr__(self, "train_mixes", validate_mixes(self.train_mixes))
        object.__setattr__(self, "disc_dims", tuple(int(d) for d in self.disc_dims))
        if any(d < 0 for d in self.disc_dims) or len(set(self.disc_dims)) != len(self.disc_dims):
            raise InvalidInputError(f"disc_dims must be distinct dims >= 0, got {list(self.disc_dims)}")
        if self.sac_impl not in SAC_IMPLS:
            raise InvalidInputError(f"unknown sac_impl {self.sac_impl!r}; known: {', '.join(SAC_IMPLS)}")
        if self.disc_norm not in DISC_NORMS:
            raise InvalidInputError(f"unknown disc_norm {self.disc_norm!r}; known: "
                                    f"{', '.join(DISC_NORMS)}")
        self.sac_ent_coef  # validates ent_coef  # noqa: B018
        # one spelling: --set ent_coef=0.05 parses as a number, a recipe writes "0.05"
        object.__setattr__(self, "ent_coef", str(self.ent_coef).strip())
        _positive = ("n_envs", "batch_size", "buffer_size", "train_freq", "gradient_steps",
                     "disc_layers", "layers", "horizon", "disc_updates")
        if int(self.n_skills) != self.n_skills or self.n_skills < 2:
            raise InvalidInputError(f"n_skills must be an integer >= 2, got {self.n_skills!r}")
        if self.total_steps <= 0:
            raise InvalidInputError(f"total_steps must be > 0, got {self.total_steps!r}")
        for name in _positive:
            if getattr(self, name) <= 0:
                raise InvalidInputError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("hidden", "disc_hidden", "learning_starts", "checkpoint_every"):
            if getattr(self, name) < 0:
                raise InvalidInputError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if not (self.reward_scale > 0 and math.isfinite(self.reward_scale)):
            raise InvalidInputError(f"reward_scale must be a finite number > 0, got {self.reward_scale!r}")
        if not math.isfinite(self.reward_shift):
            raise InvalidInputError(f"reward_shift must be a finite number, got {self.reward_shift!r}")
        if not 0 <= self.disc_noise_ramp <= 1:
            raise InvalidInputError(f"disc_noise_ramp must be a share of total_steps in [0, 1], "
                                    f"got {self.disc_noise_ramp!r}")
        if self.disc_noise_ramp and not self.disc_noise:
            raise InvalidInputError(f"disc_noise_ramp {self.disc_noise_ramp!r} ramps disc_noise, "
                                    f"which is 0: set disc_noise too")
        check_discriminator_settings(self.disc_noise, self.disc_mixup, self.disc_primitive_only,
                                     self.disc_still, self.disc_still_penalty,
                                     self.disc_still_steps, self.disc_updates, _DISC_NAMES)
        if isinstance(self.deterministic_envs, bool) or int(self.deterministic_envs) != (
                self.deterministic_envs) or not 0 <= self.deterministic_envs < self.n_envs:
            raise InvalidInputError(f"deterministic_envs must be an integer in [0, n_envs - 1] (one env "
                                    f"at least samples), got {self.deterministic_envs!r} with n_envs "
                                    f"{self.n_envs}")
        if not (self.latent_smoothness >= 0 and math.isfinite(self.latent_smoothness)):
            raise InvalidInputError(f"latent_smoothness must be a finite number >= 0, got "
                                    f"{self.latent_smoothness!r}")
        if self.latent_smoothness and self.algorithm != "lts":
            raise InvalidInputError(f"latent_smoothness {self.latent_smoothness!r} smooths transition "
                                    f"paths: it needs algorithm lts, got {self.algorithm!r}")
        if not (self.alpha >= 0 and math.isfinite(self.alpha)):
            raise InvalidInputError(f"alpha must be a finite number >= 0, got {self.alpha!r}")
        for name in ("p_transition", "relabel_fraction", "gamma", "tau", "target_entropy_ratio"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise InvalidInputError(f"{name} must lie in [0, 1], got {value!r}")
        for name in ("learning_rate", "disc_lr"):
            if not getattr(self, name) > 0:
                raise InvalidInputError(f"{name} must be > 0, got {getattr(self, name)!r}")
        # last: makes the env once (imports a user's module), after every cheap check
        object.__setattr__(self, "_spec", env_spec(
            self.env, kwargs=self.env_kwargs, features=self.features or None,
            horizon=self.horizon, disc_dims=self.disc_dims))

    @property
    def env_spec(self) -> EnvSpec:
        """The record that makes this run's env (what its library's manifest carries)."""
        return self._spec  # type: ignore[attr-defined]

    @property
    def effective_p_transition(self) -> float:
        """The p_transition actually used: 0 for DIAYN."""
        return 0.0 if self.algorithm == "diayn" else float(self.p_transition)

    @property
    def sac_ent_coef(self) -> str | float:
        """``ent_coef`` as SB3 takes it: the string auto / auto_X, or a float > 0."""
        text = str(self.ent_coef).strip()
        try:
            if text == "auto" or (text.startswith("auto_") and float(text[5:]) > 0):
                return text
            value = float(text)
        except ValueError:
            value = float("nan")
        if not (value > 0 and math.isfinite(value)):
            raise InvalidInputError(f"ent_coef must be auto, auto_X (X > 0) or a number > 0, "
                                    f"got {self.ent_coef!r}")
        return value

    @property
    def default_width(self) -> int:
        """The width for 0 (paper Table 2's two sizes, chosen by the env's spaces, not its
        name): 32 where observation and action together have at most 8 dims (classic
        control), 64 above (HalfCheetah, Hopper)."""
        return default_width(*probe_spaces(self.env_spec)[:2])

    @property
    def net_hidden(self) -> int:
        """Policy and critic width: ``hidden``, else :attr:`default_width`."""
        return self.hidden or self.default_width

    @property
    def disc_net_hidden(self) -> int:
        """Discriminator width: ``disc_hidden``, else :attr:`default_width`."""
        return self.disc_hidden or self.default_width

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict of every field."""
        d = dataclasses.asdict(self)
        for name in ("train_mixes", "disc_dims", "features"):
            d[name] = list(d[name])
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SkillConfig:
        """Rebuild a config from :meth:`to_dict`; unknown keys are an error."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise InvalidInputError(f"unknown config fields: {', '.join(unknown)}")
        data = dict(data)
        for name in ("train_mixes", "disc_dims", "features"):
            if name in data:
                data[name] = tuple(data[name])
        return cls(**data)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)


def finite_at_least(name: str, value: Any, low: float = 0.0, note: str = "") -> float:
    """``value`` as a float, refused unless finite and >= ``low`` (``note`` says what it is)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or not (math.isfinite(value) and value >= low):
        raise InvalidInputError(f"{name} must be a finite number >= {low:g}{note}, got {value!r}")
    return float(value)


def check_discriminator_settings(noise: float, mixup: float, primitive_only: bool,
                                 still: float, still_penalty: float, still_steps: int,
                                 updates: int, names: dict[str, str] | None = None) -> None:
    """The rules of the discriminator's training options, in one place: the config's fields
    (``disc_*``) and :class:`~skilllib.train.objective.SkillObjective`'s arguments obey the
    same ones (``names`` maps each rule's argument to the name the caller knows it by)."""
    n = {"noise": "noise", "mixup": "mixup", "primitive_only": "primitive_only",
         "still": "still", "still_penalty": "still_penalty", "still_steps": "still_steps",
         "updates": "updates", **(names or {})}
    finite_at_least(n["noise"], noise)
    finite_at_least(n["mixup"], mixup, note=" (a Beta concentration; 0: off)")
    if mixup and primitive_only:
        raise InvalidInputError(f"{n['mixup']} {mixup!r} needs {n['primitive_only']} false "
                                f"(mixed rows are not primitive ones)")
    finite_at_least(n["still"], still)
    finite_at_least(n["still_penalty"], still_penalty)
    if isinstance(still_steps, bool) or int(still_steps) != still_steps or still_steps < 1:
        raise InvalidInputError(f"{n['still_steps']} must be an integer >= 1, got "
                                f"{still_steps!r}")
    if still_steps > 1 and updates > 1:
        raise InvalidInputError(f"{n['still_steps']} {still_steps} > 1 needs {n['updates']} 1 "
                                f"(extra discriminator batches carry no earlier states), got "
                                f"{updates}")


#: SkillConfig's names for :func:`check_discriminator_settings`' arguments
_DISC_NAMES = {"noise": "disc_noise", "mixup": "disc_mixup",
               "primitive_only": "disc_primitive_only", "still": "disc_still",
               "still_penalty": "disc_still_penalty", "still_steps": "disc_still_steps",
               "updates": "disc_updates"}


def default_width(observation_space, action_space) -> int:
    """Paper Table 2's hidden width for these spaces: 32 where observation and action have at
    most 8 dims together (every classic-control env), 64 above (HalfCheetah, Hopper, Ant)."""
    obs = int(np.prod(observation_space.shape))
    act = 1 if action_space.shape in ((), None) else int(np.prod(action_space.shape))
    return 32 if obs + act <= 8 else 64


def _typed(name: str, annotation: str, value: Any) -> Any:
    """``value`` as the field's annotated type (an integral float is an int, an int a float;
    ``ent_coef`` also takes a number), or a ValueError naming the field and the value."""
    def bad(kind: str) -> InvalidInputError:
        return InvalidInputError(f"{name} must be {kind}, got {value!r}")

    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if annotation == "int":
        if number and float(value).is_integer():
            return int(value)
        raise bad("an integer")
    if annotation == "float":
        if number:
            return float(value)
        raise bad("a number")
    if annotation == "bool":
        if isinstance(value, bool):
            return value
        raise bad("true or false")
    if annotation == "str":
        if isinstance(value, str) or (name == "ent_coef" and number):
            return value
        raise bad("a string")
    if annotation.startswith("dict["):
        if isinstance(value, dict) and all(isinstance(k, str) for k in value):
            return dict(value)
        raise bad("a JSON object")
    if annotation.startswith("tuple["):
        kind = annotation[len("tuple["):].split(",")[0]
        if isinstance(value, (list, tuple)):
            try:
                return tuple(_typed(name, kind, v) for v in value)
            except ValueError:
                pass
        raise bad(f"a list of {'integers' if kind == 'int' else 'numbers'}")
    return value


def field_docs(cls: type) -> dict[str, str]:
    """The one-line docstring under each field of a dataclass, read from its source."""
    try:
        tree = ast.parse(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for node, following in itertools.pairwise(body):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(following, ast.Expr)
            and isinstance(following.value, ast.Constant)
            and isinstance(following.value.value, str)
        ):
            docs[node.target.id] = following.value.value.strip()
    return docs
