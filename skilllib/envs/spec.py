"""The record that makes a skill env (:class:`EnvSpec`), the paper's five envs as its named
presets (§6, App. C, Table 3), and the resolution of any gymnasium id to a checked spec.

An env is a record, not a name (like gymnasium's own ``EnvSpec``): a library's manifest carries
the :class:`EnvSpec` it was trained on, and everything that makes an env for a library makes it
from that record. Any id gymnasium can make is a skill env, including gymnasium's
``module:Name-vN`` form, which imports the user's module first.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym

from skilllib.envs.state import is_mujoco
from skilllib.errors import EnvSpecError

__all__ = ["ENVS", "EnvInfo", "EnvSpec", "env_info", "env_key", "env_spec", "make_env",
           "probe_spaces"]

DEFAULT_HORIZON = 250  # paper Table 2, max_episodes
ASSETS = Path(__file__).resolve().parents[1] / "assets"
_ID = re.compile(r"^(?:(?P<module>[A-Za-z_][\w.]*):)?(?P<name>[\w./-]+?)(?:-v(?P<version>\d+))?$")


@dataclass(frozen=True)
class EnvSpec:
    """How to make a skill env, and which of its dims the discriminator and the judge read.

    The record a library's manifest carries (``manifest["env"]["spec"]``): every consumer makes
    its env from it, in any process, with no registry lookup by name.
    """

    key: str
    """short name, the first part of the env's library names (``hopper`` in ``hopper/lts``)"""
    gym_id: str
    """gymnasium id passed to ``gymnasium.make``; ``module:Name-vN`` imports ``module`` first"""
    feature_dims: tuple[int, ...]
    """observation dims used as skill features by the judge and the plots"""
    feature_names: tuple[str, ...] = ()
    """a readable name for each feature dim (default ``obs[d]``)"""
    disc_dims: tuple[int, ...] | None = None
    """observation dims the discriminator sees; None means the full observation"""
    horizon: int = DEFAULT_HORIZON
    """episode length in env steps (the time limit it is made with)"""
    kwargs: dict[str, Any] = field(default_factory=dict)
    """keyword arguments of ``gymnasium.make`` (env parameters, e.g.
    ``terminate_when_unhealthy``), JSON values"""
    model_file: str | None = None
    """a MuJoCo model that replaces the env's own (its ``xml_file``): a file name in
    ``skilllib/assets``, or a path"""
    model_sha256: str | None = None
    """the sha256 of ``model_file``: a changed model file is refused, not silently used"""
    paper_feature_dims: tuple[int, ...] | None = None
    """the paper's judge features, where ``feature_dims`` departs from them (a stated
    deviation: ``bench/shipped_table.py --rejudge`` shows both purities)"""

    def __post_init__(self) -> None:
        object.__setattr__(self, "feature_dims", tuple(int(d) for d in self.feature_dims))
        names = tuple(self.feature_names) or tuple(f"obs[{d}]" for d in self.feature_dims)
        if len(names) != len(self.feature_dims):
            raise EnvSpecError(f"env {self.key!r}: {len(names)} feature names for "
                               f"{len(self.feature_dims)} feature dims {list(self.feature_dims)}")
        object.__setattr__(self, "feature_names", names)
        if self.disc_dims is not None:
            object.__setattr__(self, "disc_dims", tuple(int(d) for d in self.disc_dims))
        if self.paper_feature_dims is not None:
            object.__setattr__(self, "paper_feature_dims",
                               tuple(int(d) for d in self.paper_feature_dims))
        if not self.feature_dims:
            raise EnvSpecError(f"env {self.key!r}: feature_dims is empty")
        if int(self.horizon) != self.horizon or self.horizon <= 0:
            raise EnvSpecError(f"env {self.key!r}: horizon must be an integer > 0, got "
                               f"{self.horizon!r}")
        object.__setattr__(self, "horizon", int(self.horizon))
        if not isinstance(self.kwargs, dict):
            raise EnvSpecError(f"env {self.key!r}: kwargs must be a dict, got {self.kwargs!r}")
        try:
            json.dumps(self.kwargs)
        except (TypeError, ValueError):
            raise EnvSpecError(f"env {self.key!r}: make kwargs must be JSON values (they travel "
                               f"in the manifest), got {self.kwargs!r}") from None
        for reserved in ("max_episode_steps", "xml_file"):
            if reserved in self.kwargs:
                raise EnvSpecError(f"env {self.key!r}: give {reserved} as the spec's "
                                   f"{'horizon' if reserved == 'max_episode_steps' else 'model_file'}"
                                   f", not as a make kwarg")

    @property
    def module(self) -> str | None:
        """The module ``gym_id`` imports before making the env (``module:Name-vN``), if any."""
        module, sep, _ = self.gym_id.rpartition(":")
        return module if sep else None

    def model_path(self) -> Path | None:
        """The replacement model file, its sha256 checked; None where the env keeps its own."""
        if self.model_file is None:
            return None
        path = Path(self.model_file)
        if not path.is_absolute():
            path = ASSETS / path
        try:
            digest = hashlib.sha256(path.read_bytes()).hexdigest()
        except OSError as err:
            raise EnvSpecError(f"env {self.key!r}: cannot read its model file {str(path)!r} "
                               f"({err.strerror})") from None
        if self.model_sha256 is not None and digest != self.model_sha256:
            raise EnvSpecError(f"env {self.key!r}: model file {str(path)!r} has sha256 "
                               f"{digest[:12]}..., the spec records {self.model_sha256[:12]}...: "
                               f"it is not the model the skills were trained on")
        return path

    def make(self, max_episode_steps: int | None = None, **kwargs: Any) -> gym.Env:
        """The env, with the spec's horizon unless overridden; ``kwargs`` (``render_mode``,
        env parameters) go over the spec's own make kwargs."""
        steps = self.horizon if max_episode_steps is None else max_episode_steps
        if isinstance(steps, bool) or int(steps) != steps or steps <= 0:
            raise EnvSpecError(f"max_episode_steps must be an integer > 0, got "
                             f"{max_episode_steps!r}")
        options = {**self.kwargs, **kwargs}
        model = self.model_path()
        if model is not None and "xml_file" not in options:
            options["xml_file"] = str(model)
        self.import_module()
        try:
            return gym.make(self.gym_id, max_episode_steps=int(steps), **options)
        except gym.error.Error as err:
            raise EnvSpecError(f"env {self.key!r}: gymnasium cannot make {self.gym_id!r}: "
                               f"{err}") from None

    def import_module(self) -> None:
        """Import the module of a ``module:Name-vN`` id (which registers the env); an
        :class:`EnvSpecError` naming it when it does not import."""
        if self.module is None:
            return
        try:
            importlib.import_module(self.module)
        except Exception as err:  # the user's module: whatever it raises, name it
            raise EnvSpecError(f"env {self.key!r}: module {self.module!r} of gymnasium id "
                               f"{self.gym_id!r} does not import ({type(err).__name__}: {err})"
                               ) from None

    def replace(self, **changes: Any) -> EnvSpec:
        """A copy with ``changes``."""
        return dataclasses.replace(self, **changes)

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (the manifest's ``env.spec``)."""
        d = dataclasses.asdict(self)
        for name in ("feature_dims", "feature_names", "disc_dims", "paper_feature_dims"):
            if d[name] is not None:
                d[name] = list(d[name])
        return d

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> EnvSpec:
        """The spec :meth:`to_json` wrote; unknown fields are an error."""
        if not isinstance(data, dict):
            raise EnvSpecError(f"an env spec is a JSON object, got {type(data).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise EnvSpecError(f"env spec {data.get('key')!r}: unknown fields "
                               f"{', '.join(unknown)}")
        missing = sorted({"key", "gym_id", "feature_dims"} - set(data))
        if missing:
            raise EnvSpecError(f"env spec {data.get('key')!r}: missing {', '.join(missing)}")
        return cls(**data)

    @classmethod
    def from_manifest(cls, manifest: dict[str, Any]) -> EnvSpec:
        """The spec a skills manifest records. A manifest written before specs travelled
        (schema 1) is migrated: its preset, with the horizon and features it records."""
        env = manifest.get("env") or {}
        if "spec" in env:
            return cls.from_json(env["spec"])
        key = env.get("key")
        if key not in ENVS:
            raise EnvSpecError(f"{manifest.get('name')}@{manifest.get('version')}: its manifest "
                               f"records no env spec and env {key!r} is no preset")
        preset = ENVS[key]
        horizon = (env.get("kwargs") or {}).get("max_episode_steps", preset.horizon)
        dims = manifest.get("feature_dims") or preset.feature_dims
        names = manifest.get("feature_names") or preset.feature_names
        disc = manifest.get("discriminator_input_dims")
        return preset.replace(horizon=int(horizon), feature_dims=tuple(dims),
                              feature_names=tuple(names),
                              disc_dims=None if disc is None else tuple(disc))


EnvInfo = EnvSpec  # the name of the record before specs travelled with libraries


def _preset(key: str, gym_id: str, dims: tuple[int, ...], names: tuple[str, ...],
            model_file: str | None = None, **rest: Any) -> EnvSpec:
    digest = None
    if model_file is not None:
        digest = hashlib.sha256((ASSETS / model_file).read_bytes()).hexdigest()
    return EnvSpec(key, gym_id, dims, names, model_file=model_file, model_sha256=digest, **rest)


ENVS: dict[str, EnvSpec] = {
    spec.key: spec
    for spec in (
        # the pole angle is the paper's feature; primitives that survive hold the pole upright
        # at different places on the track, so the cart position stands beside it
        _preset("cartpole", "CartPole-v1", (2, 0), ("pole angle", "cart position"),
                paper_feature_dims=(2,)),
        _preset("mountaincar", "MountainCar-v0", (0,), ("position",)),
        _preset("mountaincar-continuous", "MountainCarContinuous-v0", (0,), ("position",)),
        # sin(angle) is the paper's feature; the angular velocity beside it lets the judge tell
        # apart skills that spin the same way at different speeds or in opposite directions
        _preset("pendulum", "Pendulum-v1", (1, 2), ("sin(angle)", "angular velocity")),
        # obs[8] is the root's x-velocity and obs[1] its pitch angle (the paper used frames)
        # gymnasium's model less its deprecated settotalmass, with the same masses
        _preset("halfcheetah", "HalfCheetah-v5", (8, 1), ("x-velocity", "pitch"),
                model_file="half_cheetah.xml"),
    )
}
"""The paper's five envs: named presets of :class:`EnvSpec`, nothing more."""


def env_info(key: str) -> EnvSpec:
    """The preset named ``key``; ``ValueError`` naming the key when there is none."""
    try:
        return ENVS[key]
    except KeyError:
        raise EnvSpecError(f"unknown env {key!r}; presets: {', '.join(ENVS)}") from None


def env_key(gym_id: str) -> str:
    """The short name of a gymnasium id: ``my_pkg.envs:PointMass-v0`` -> ``pointmass``."""
    match = _ID.match(gym_id.strip())
    name = (match.group("name") if match else gym_id).rsplit("/", 1)[-1]
    key = re.sub(r"[^a-z0-9._-]", "", name.lower())
    if not key or not key[0].isalnum():
        raise EnvSpecError(f"gymnasium id {gym_id!r} gives no usable short name; name the env")
    return key


_PROBED: dict[str, tuple[gym.Space, gym.Space, bool]] = {}


def probe_spaces(spec: EnvSpec) -> tuple[gym.Space, gym.Space, bool]:
    """``(observation_space, action_space, is_mujoco)`` of the env the spec makes (made once
    per process and spec)."""
    token = json.dumps(spec.to_json(), sort_keys=True)
    if token not in _PROBED:
        env = spec.make()
        try:
            _PROBED[token] = (env.observation_space, env.action_space, is_mujoco(env))
        finally:
            env.close()
    return _PROBED[token]


def env_spec(
    env: str | EnvSpec,
    *,
    kwargs: dict[str, Any] | None = None,
    features: Sequence[int] | None = None,
    horizon: int | None = None,
    disc_dims: Sequence[int] | None = None,
    check: bool = True,
) -> EnvSpec:
    """The spec of ``env``: a preset key, any gymnasium id (``Hopper-v5``,
    ``my_pkg.envs:PointMass-v0``) or a spec, with the given parts replaced.

    ``features`` default to the preset's; for another id to the discriminator's dims where
    they are given, else the whole observation. ``check`` makes the env once and refuses what
    the skill trainers cannot run (an id gymnasium does not know, a module that does not
    import, a feature or discriminator dim out of range, a space other than a flat Box
    observation and a Box or Discrete action) with an :class:`EnvSpecError` naming it.
    """
    whole_observation = False  # a bare gymnasium id's stated default, set once its size is known
    if isinstance(env, EnvSpec):
        spec = env
    elif not isinstance(env, str) or not env.strip():
        raise EnvSpecError(f"env must be a preset key or a gymnasium id, got {env!r}")
    elif env in ENVS:
        spec = ENVS[env]
    else:
        gym_id = env.strip()
        spec = EnvSpec(env_key(gym_id), gym_id, (0,))
        spec.import_module()
        try:
            gym.spec(gym_id.rpartition(":")[2] if spec.module else gym_id)
        except gym.error.Error as err:
            raise EnvSpecError(f"unknown env {gym_id!r}: neither a preset ({', '.join(ENVS)}) "
                               f"nor an id gymnasium knows ({err})") from None
        features = features or disc_dims
        whole_observation = not features
    changes: dict[str, Any] = {}
    if kwargs:
        changes["kwargs"] = {**spec.kwargs, **kwargs}
    if horizon is not None:
        changes["horizon"] = horizon
    if disc_dims is not None:
        changes["disc_dims"] = tuple(disc_dims) or None
    if features:
        dims = tuple(int(d) for d in features)
        known = dict(zip(spec.feature_dims, spec.feature_names))
        changes["feature_dims"] = dims
        changes["feature_names"] = tuple(known.get(d, f"obs[{d}]") for d in dims)
    spec = spec.replace(**changes) if changes else spec
    if not check:
        return spec
    obs_space, act_space, _ = probe_spaces(spec)
    if not (isinstance(obs_space, gym.spaces.Box) and len(obs_space.shape) == 1):
        raise EnvSpecError(f"env {spec.gym_id!r}: the skill trainers need a flat Box observation "
                           f"space, got {obs_space}")
    if not isinstance(act_space, (gym.spaces.Box, gym.spaces.Discrete)) or (
            isinstance(act_space, gym.spaces.Box) and len(act_space.shape) != 1):
        raise EnvSpecError(f"env {spec.gym_id!r}: the skill trainers take a flat Box or a "
                           f"Discrete action space, got {act_space}")
    obs_dim = int(obs_space.shape[0])
    if whole_observation:
        spec = spec.replace(feature_dims=tuple(range(obs_dim)), feature_names=())
    for what, dims in (("discriminator", spec.disc_dims or ()), ("feature", spec.feature_dims)):
        bad = [d for d in dims if not 0 <= d < obs_dim]
        if bad or len(set(dims)) != len(dims):
            raise EnvSpecError(f"env {spec.gym_id!r}: {what} dims {list(dims)} must be distinct "
                               f"observation dims in [0, {obs_dim - 1}]")
    return spec


def make_env(env: str | EnvSpec, max_episode_steps: int | None = None, **kwargs: Any) -> gym.Env:
    """Make the env of a spec, a preset key or a gymnasium id, with the spec's horizon (250
    for the presets) unless ``max_episode_steps`` is given.

    ``kwargs`` go to ``gymnasium.make`` (``render_mode``, env parameters).
    """
    spec = env if isinstance(env, EnvSpec) else env_spec(env, check=False)
    return spec.make(max_episode_steps, **kwargs)


