"""Downstream switching tasks: new tasks that need several behaviours in sequence.

Each task is a gymnasium env over the base env the skill libraries were trained on, registered
as ``skilllib/<Name>-v0`` (and ``skilllib/<Name>Sparse-v0``) when ``skilllib`` is imported
(numpy and gymnasium only, never torch). Its observation is the base observation followed by
the task features (the current target, then the share of the current segment left), so
``obs[:base_dim]`` is exactly what a skill policy takes. An episode is a schedule of segments,
each with its own target, drawn from the reset seed and never the same twice in a row. Every
step's ``info`` has ``"target"`` (the target in force during that step) and ``"segment"`` (its
index); the step that ends a segment has ``"segment_success"`` (whether that segment, of target
``info["target"]``, succeeded; a fall ends the segment in force as a failure); the last step's
``info`` has ``"success"``, the share of the segments that succeeded.

The dense variant pays a per-step shaping of the task's rule (a gradient a flat learner can
climb); the sparse one pays +1 at the end of each segment that succeeds and 0 otherwise (a
flat learner must explore). Success is the same in both.

- ``HalfCheetahVelocitySchedule``: 1000 steps, 4 segments of 250, target forward velocity
  v* ∈ {−1, −0.5, 0.5, 1} m/s; dense reward −|ẋ − v*| (ẋ the root's x-velocity, obs[8]); a
  segment succeeds when the mean ẋ over its last 100 steps is within 0.3 m/s of v* (a gait's
  velocity oscillates within a stride, so the rule is on the mean).
- ``CartPolePositionSchedule``: CartPole's dynamics, 1000 steps, 4 segments of 250, target cart
  position x* ∈ {−1, −0.5, 0, 0.5, 1}; dense reward 1 − |x − x*|/2.4 per step alive; a fall ends
  the episode (the segments left fail); a segment succeeds when the pole stays up through it and
  the mean |x − x*| over its last 50 steps is ≤ 0.2.
- ``PendulumModeSchedule``: 600 steps, 3 segments of 200, a mode from {spin counter-clockwise,
  spin clockwise, hang still}; a spin segment succeeds when θ̇ has the mode's sign and |θ̇| ≥ 3
  on ≥ 80 % of its last 50 steps, hang-still when cos θ ≤ −0.9 and |θ̇| ≤ 0.5 on ≥ 80 % of them;
  dense reward: spin clip(σ·θ̇/3, −1, 1) with σ the mode's sign, hang still −cos θ −
  min(|θ̇|, 3)/3 (1 at best, hanging motionless).
- ``MountainCarWaypoints``: the continuous-action car (the discrete libraries do not separate
  their skills yet), 1000 steps, waypoints in order: the left hill (x ≤ −1.0), the flag
  (x ≥ 0.45), the left hill, the flag; a segment is the time until its waypoint is reached, and
  the episode ends when all four are. Sparse reward +1 per waypoint reached in order (by the
  segment rule this is also what the dense rule pays), so the dense variant adds a
  potential-based shaping, (|x − x_w| − |x' − x_w|)/1.8 towards the waypoint w sought; the
  features are the waypoint's side (−1 left hill, +1 flag) and the share of the episode left.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from skilllib.envs import EnvSpec, env_spec

__all__ = ["EDITION", "TASKS", "CartPolePositionSchedule", "HalfCheetahVelocitySchedule",
           "MountainCarWaypoints", "PendulumModeSchedule", "SwitchingTask", "register_tasks",
           "run_episodes", "task_ids"]


class SwitchingTask(gym.Env):
    """A schedule of segments over a base env; subclasses set the rules (module docstring).

    ``env`` names the base env: a preset key, any gymnasium id (``my_pkg.envs:PointMass-v0``)
    or an :class:`skilllib.envs.EnvSpec`. A master over a library passes the library's own
    spec (``env=skills.env_spec``), so the task runs the env the skills were trained on.
    """

    metadata = {"render_modes": []}  # noqa: RUF012
    env: str | EnvSpec = ""
    horizon: int = 1000
    segment_steps: int = 250
    targets: tuple = ()
    feature_low: tuple = ()
    feature_high: tuple = ()
    #: the second edition's rules (``-v1`` ids): the episode's share left in the observation
    #: (after the segment's share left), so every end — the schedule's, a fall, time — is
    #: ``terminated``, never truncated (a learner bootstraps nothing past the end)
    edition: int = 0

    def __init__(self, sparse: bool = False, env: str | EnvSpec | dict | None = None):
        self.sparse = bool(sparse)
        if isinstance(env, dict):  # a spec as JSON, e.g. from gymnasium.make's kwargs
            env = EnvSpec.from_json(env)
        own = self.env or getattr(self, "env_key", "")
        if not own and env is None:
            raise TypeError(f"{type(self).__name__} names no base env: set the class attribute "
                            f"env (a preset key, a gymnasium id or an EnvSpec)")
        self.env_spec = env_spec(own if env is None else env, check=False)
        self._env = self.env_spec.make(max_episode_steps=self.horizon).unwrapped
        base = self._env.observation_space
        self.base_dim = int(base.shape[0])
        clocks = 2 if self.edition else 1
        low = np.concatenate([base.low, self.feature_low, [0.0] * clocks]).astype(np.float32)
        high = np.concatenate([base.high, self.feature_high, [1.0] * clocks]).astype(np.float32)
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self.action_space = self._env.action_space
        self.n_segments = self.horizon // self.segment_steps
        self._schedule: list = []
        self._base_obs = np.zeros(self.base_dim)

    # -- the rules: what a subclass defines ---------------------------------------------------

    def features(self, target) -> np.ndarray:
        """The target's features (``feature_low``'s length)."""
        return np.array([target], dtype=np.float32)

    def measure(self, obs: np.ndarray, target) -> np.ndarray | float:
        """What a segment's success is judged on, recorded at every step (from the new obs)."""
        raise NotImplementedError

    def dense_reward(self, prev_obs: np.ndarray, obs: np.ndarray, target) -> float:
        raise NotImplementedError

    def segment_succeeded(self, measures: list, target) -> bool:
        raise NotImplementedError

    def fell(self, terminated: bool) -> bool:
        """Whether the base env's termination ends the task (a fallen pole)."""
        return bool(terminated)

    def shortcuts(self, seed: int = 0) -> dict[str, Callable[[np.ndarray], np.ndarray]]:
        """The shortcuts known for this task beyond the generic ones (random actions, each
        constant action), by name: scripted policies from a batch of task observations to base
        actions that fair rules must not let pass (a gait held whatever the target, an energy
        pump). The benchmark measures each on its held-out episodes and reports those above
        ``skilllib.downstream.shortcuts.SHORTCUT_BAR``. None of its own by default."""
        return {}

    def draw_schedule(self) -> list:
        """The episode's targets, from the reset seed, never the same twice in a row."""
        schedule = [self.targets[self.np_random.integers(len(self.targets))]]
        while len(schedule) < self.n_segments:
            others = [t for t in self.targets if t != schedule[-1]]
            schedule.append(others[self.np_random.integers(len(others))])
        return schedule

    def rules(self) -> dict[str, Any]:
        """What fixes this task's rules, as JSON: its class, the base env's spec, ``sparse``,
        every public data attribute of its classes and of the instance (targets, tolerances,
        lengths, ...; their digest where they run long), and a digest of the source of its
        classes defined outside skilllib (so a changed ``measure`` or ``segment_succeeded``
        counts too; None where the source cannot be read, e.g. a class made in ``exec``). The benchmark keys a user task's saved jobs by
        it, so that a changed rule retrains them; a built-in task's rules are fixed by its id
        (a change is a new edition)."""
        data: dict[str, Any] = {}
        classes = [c for c in reversed(type(self).__mro__) if issubclass(c, SwitchingTask)]
        for owner in [*(vars(c) for c in classes), vars(self)]:
            for name, value in owner.items():
                if not name.startswith("_") and name not in ("env", "metadata", "env_spec"):
                    plain = _plain(value)
                    if plain is not _NOT_PLAIN:
                        data[name] = plain
        own = [c for c in classes if not c.__module__.startswith("skilllib.")]
        data = dict(sorted(data.items()))
        text = json.dumps(data, sort_keys=True)
        if len(text) > _RULES_INLINE:  # a lookup table, say: its digest, not its values
            data = {"sha256": hashlib.sha256(text.encode()).hexdigest()}
        return {"class": f"{type(self).__module__}:{type(self).__qualname__}",
                "env": self.env_spec.to_json(), "data": data,
                "source": _source_digest(own) if own else ""}

    # -- gymnasium ----------------------------------------------------------------------------

    def _clocks(self, left: float) -> list[float]:
        """The time features: the share of the segment left (of the episode for a waypoint
        task), and in the second edition the share of the episode left."""
        clocks = [max(left, 0.0)]
        if self.edition:
            clocks.append(max(1.0 - self._t / self.horizon, 0.0))
        return clocks

    def _obs(self) -> np.ndarray:
        segment = min(self._segment, len(self._schedule) - 1)
        left = 1.0 - self._seg_t / self.segment_steps
        return np.concatenate([np.asarray(self._base_obs, np.float32),
                               self.features(self._schedule[segment]),
                               self._clocks(left)]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        # the base env's seed comes from the task's stream, so one seed fixes both
        base_seed = None if seed is None else int(self.np_random.integers(2 ** 31))
        self._base_obs, _ = self._env.reset(seed=base_seed)
        self._schedule = self.draw_schedule()
        self._t = self._seg_t = self._segment = 0
        self._measures: list = []
        self._successes: list[bool] = []
        return self._obs(), {"target": self._schedule[0], "segment": 0}

    def step(self, action):
        target, segment = self._schedule[self._segment], self._segment
        prev = self._base_obs
        self._base_obs, _, base_terminated, _, _ = self._env.step(action)
        self._t += 1
        self._seg_t += 1
        self._measures.append(self.measure(self._base_obs, target))
        terminated = self.fell(base_terminated)
        reward = 0.0 if self.sparse else self.dense_reward(prev, self._base_obs, target)
        info = {"target": target, "segment": segment}
        if terminated:
            info["segment_success"] = False
        elif self._seg_t >= self.segment_steps:
            success = self.segment_succeeded(self._measures, target)
            self._successes.append(success)
            info["segment_success"] = bool(success)
            if self.sparse:
                reward += float(success)
            self._segment += 1
            self._seg_t = 0
            self._measures = []
        done = self._segment >= self.n_segments
        if self.edition:  # the clock is in the observation: every end is the task's end
            terminated = terminated or done or self._t >= self.horizon
            truncated = False
        else:
            truncated = not terminated and self._t >= self.horizon
            terminated = terminated or (done and not truncated)
        if terminated or truncated:
            info["success"] = sum(self._successes) / self.n_segments
        return self._obs(), float(reward), bool(terminated), bool(truncated), info

    def close(self) -> None:
        self._env.close()


_NOT_PLAIN = object()
_RULES_INLINE = 4096  # a task's data attributes longer than this (as JSON) key its jobs by digest


def _plain(value: Any) -> Any:
    """``value`` as JSON data (numbers, strings, booleans, None, lists and string-keyed dicts
    of them), else ``_NOT_PLAIN`` (methods, properties, spaces, envs)."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (tuple, list, np.ndarray)):
        items = [_plain(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
        return _NOT_PLAIN if any(v is _NOT_PLAIN for v in items) else items
    if isinstance(value, dict) and all(isinstance(k, str) for k in value):
        items = {k: _plain(v) for k, v in sorted(value.items())}
        return _NOT_PLAIN if any(v is _NOT_PLAIN for v in items.values()) else items
    return _NOT_PLAIN


def _source_digest(classes: list[type]) -> str | None:
    import inspect

    try:
        text = "\n".join(inspect.getsource(c) for c in classes)
    except (OSError, TypeError):
        return None
    return hashlib.sha256(text.encode()).hexdigest()


class HalfCheetahVelocitySchedule(SwitchingTask):
    """Run at a scheduled forward velocity, four segments of 250 steps (module docstring)."""

    env = "halfcheetah"
    targets = (-1.0, -0.5, 0.5, 1.0)
    feature_low, feature_high = (-1.0,), (1.0,)
    window, tolerance = 100, 0.3

    def measure(self, obs, target):
        return float(obs[8])

    def dense_reward(self, prev_obs, obs, target):
        return -abs(float(obs[8]) - target)

    def segment_succeeded(self, measures, target):
        return abs(float(np.mean(measures[-self.window:])) - target) <= self.tolerance

    def fell(self, terminated):
        return False


class CartPolePositionSchedule(SwitchingTask):
    """Hold the pole up with the cart at a scheduled position (module docstring)."""

    env = "cartpole"
    targets = (-1.0, -0.5, 0.0, 0.5, 1.0)
    feature_low, feature_high = (-1.0,), (1.0,)
    window, tolerance, track = 50, 0.2, 2.4

    def measure(self, obs, target):
        return abs(float(obs[0]) - target)

    def dense_reward(self, prev_obs, obs, target):
        return 1.0 - abs(float(obs[0]) - target) / self.track

    def segment_succeeded(self, measures, target):
        return float(np.mean(measures[-self.window:])) <= self.tolerance


class PendulumModeSchedule(SwitchingTask):
    """Spin one way, the other way, or hang still, three segments of 200 (module docstring)."""

    env = "pendulum"
    horizon, segment_steps = 600, 200
    MODES = ("spin counter-clockwise", "spin clockwise", "hang still")
    targets = (0, 1, 2)
    feature_low, feature_high = (0.0, 0.0, 0.0), (1.0, 1.0, 1.0)
    window, share, speed = 50, 0.8, 3.0

    def features(self, target):
        return np.eye(3, dtype=np.float32)[target]

    def measure(self, obs, target):
        cos, velocity = float(obs[0]), float(obs[2])
        if target == 2:
            return cos <= -0.9 and abs(velocity) <= 0.5
        sign = 1.0 if target == 0 else -1.0
        return sign * velocity >= self.speed

    def dense_reward(self, prev_obs, obs, target):
        cos, velocity = float(obs[0]), float(obs[2])
        if target == 2:
            return -cos - min(abs(velocity), self.speed) / self.speed
        sign = 1.0 if target == 0 else -1.0
        return float(np.clip(sign * velocity / self.speed, -1.0, 1.0))

    def segment_succeeded(self, measures, target):
        return float(np.mean(measures[-self.window:])) >= self.share

    def fell(self, terminated):
        return False


class MountainCarWaypoints(SwitchingTask):
    """Left hill, flag, left hill, flag, in order, within 1000 steps (module docstring)."""

    env = "mountaincar-continuous"
    segment_steps = 1000  # a segment lasts until its waypoint is reached
    WAYPOINTS = (-1.0, 0.45, -1.0, 0.45)
    targets = (-1.0, 0.45)
    feature_low, feature_high = (-1.0,), (1.0,)
    n_waypoints, width = 4, 1.8

    def __init__(self, sparse: bool = False, env: str | EnvSpec | dict | None = None):
        super().__init__(sparse, env)
        self.n_segments = self.n_waypoints

    def draw_schedule(self):
        return list(self.WAYPOINTS)

    def features(self, target):
        return np.array([-1.0 if target < 0 else 1.0], dtype=np.float32)

    def _obs(self):
        left = 1.0 - self._t / self.horizon
        segment = min(self._segment, self.n_waypoints - 1)
        return np.concatenate([np.asarray(self._base_obs, np.float32),
                               self.features(self._schedule[segment]), self._clocks(left)]
                              ).astype(np.float32)

    def reached(self, obs: np.ndarray, target: float) -> bool:
        """Whether the base env's ``obs`` has reached waypoint ``target``."""
        x = float(obs[0])
        return x <= target if target < 0 else x >= target

    def dense_reward(self, prev_obs, obs, target):
        shaping = (abs(float(prev_obs[0]) - target) - abs(float(obs[0]) - target)) / self.width
        return float(self.reached(obs, target)) + shaping

    def fell(self, terminated):
        return False  # the base env's own goal is one waypoint here, not the end

    def step(self, action):
        target, segment = self._schedule[self._segment], self._segment
        prev = self._base_obs
        self._base_obs, _, _, _, _ = self._env.step(action)
        self._t += 1
        reached = self.reached(self._base_obs, target)
        reward = float(reached) if self.sparse else self.dense_reward(prev, self._base_obs,
                                                                      target)
        if reached:
            self._successes.append(True)
            self._segment += 1
        out_of_time = self._t >= self.horizon
        terminated = self._segment >= self.n_waypoints
        if self.edition:  # the clock is in the observation: running out of time ends the task
            terminated, truncated = terminated or out_of_time, False
        else:
            truncated = not terminated and out_of_time
        info = {"target": target, "segment": segment}
        if reached or out_of_time:  # the waypoint sought when time ran out was missed
            info["segment_success"] = bool(reached)
        if terminated or truncated:
            info["success"] = sum(self._successes) / self.n_waypoints
        return self._obs(), float(reward), bool(terminated), bool(truncated), info


#: task name -> its class; each is registered dense and sparse
TASKS: dict[str, type[SwitchingTask]] = {
    "HalfCheetahVelocitySchedule": HalfCheetahVelocitySchedule,
    "CartPolePositionSchedule": CartPolePositionSchedule,
    "PendulumModeSchedule": PendulumModeSchedule,
    "MountainCarWaypoints": MountainCarWaypoints,
}


#: the benchmark's current edition of the tasks: ``-v1`` (tasks_v1.py); ``-v0`` stays registered
EDITION = 1


def _classes(edition: int) -> dict[str, str]:
    """Task name -> the entry point of its class in ``edition``."""
    if edition == 0:
        return {name: f"skilllib.downstream.tasks:{name}" for name in TASKS}
    return {name: f"skilllib.downstream.tasks_v1:{name}V1" for name in TASKS}


def task_ids(edition: int | None = None) -> list[str]:
    """The registered task ids of ``edition`` (0 or 1; None: both, the first edition's first),
    dense then sparse for each task."""
    editions = (0, 1) if edition is None else (edition,)
    return [f"skilllib/{name}{variant}-v{e}" for e in editions for name in TASKS
            for variant in ("", "Sparse")]


def register_tasks() -> None:
    """Register every task of both editions with gymnasium (once; importing ``skilllib`` does
    it)."""
    for edition in (0, 1):
        for name, entry_point in _classes(edition).items():
            for variant, sparse in (("", False), ("Sparse", True)):
                task_id = f"skilllib/{name}{variant}-v{edition}"
                if task_id not in gym.registry:
                    gym.register(id=task_id, entry_point=entry_point, kwargs={"sparse": sparse},
                                 disable_env_checker=True)


def run_episodes(make: Callable[[], gym.Env], act: Callable[[np.ndarray], np.ndarray],
                 seeds: Sequence[int]) -> dict[str, list[float]]:
    """One episode from each seed, all in lockstep with one ``act(obs_batch)`` per step:
    each episode's ``success`` (its last ``info``'s), return and ``segments`` (``[target,
    succeeded]`` for each segment that ended). ``make()`` builds one env (a task, or a meta env
    over one, whose step returns the info of the task's last step). An env class with a
    ``step_batch(envs, actions)`` (a list of ``step`` results) steps its live envs at once
    through it."""
    envs = [make() for _ in seeds]
    step_batch = getattr(type(envs[0]), "step_batch", None) if envs else None
    try:
        obs = np.stack([env.reset(seed=int(s))[0] for env, s in zip(envs, seeds)])
        live = np.ones(len(envs), dtype=bool)
        returns = np.zeros(len(envs))
        success = np.zeros(len(envs))
        segments: list[list] = [[] for _ in envs]
        while live.any():
            rows = np.flatnonzero(live)
            actions = act(obs[rows])
            steps = (step_batch([envs[row] for row in rows], actions) if step_batch
                     else [envs[row].step(action) for row, action in zip(rows, actions)])
            for row, (o, r, terminated, truncated, info) in zip(rows, steps):
                obs[row] = o
                returns[row] += r
                for ended in info.get("segments_ended", ()):
                    segments[row].append(list(ended))
                if "segment_success" in info and "segments_ended" not in info:
                    segments[row].append([info["target"], info["segment_success"]])
                if terminated or truncated:
                    live[row] = False
                    success[row] = info["success"]
    finally:
        for env in envs:
            env.close()
    return {"success": success.tolist(), "return": returns.tolist(), "segments": segments}
