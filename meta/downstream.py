"""Masters over a skill library on a downstream task (:mod:`skilllib.downstream`).

:class:`DownstreamMetaEnv` is a gymnasium env over one task env and one skill set: each meta
step holds one decision for ``hold`` base steps (fewer when the task ends) and returns the
task's summed reward; the meta observation is the task's own observation (the base state, the
target, the share of the segment left), and the last step's ``info`` carries the task's
``success``. The decision, by mode:

- ``select``: Discrete(N), run primitive ω_a (DIAYN's hierarchical baseline);
- ``weights``: Box(N) logits, softmax weights w, the base action Σ w_n π(s, ω_n) (the mixture
  of action probabilities, its argmax, for Discrete actions): the paper's DIAYN-master;
- ``latent``: Box(N) logits, softmax weights w, then the transitional latent between the two
  primitives of largest weight, ``z = (1 − m)·ω_i + m·ω_j`` with ``m = w_j / (w_i + w_j)``: one
  continuous choice, no harder to explore than the weights, that reaches every primitive and
  every transitional skill of the library (LTS's latents lie on such paths);
- ``grid``: Discrete(G), one of the G distinct latents of the library (:func:`latent_grid`: the
  N primitives and every transitional skill z_{i,j,k}, 58 for N = 4 and K = 10): a choice
  among every skill the library holds, as easy to learn as ``select``;
- ``latent-flat``: MultiDiscrete([N, N, K+1]) = (i, j, k) → z_{i,j,k}, the flat form (kept to
  measure against ``latent``: its N·N·(K+1) joint choices explore worse).

:func:`train_master` trains a master (``meta.learners``: PPO, DQN or SAC of stable-baselines3)
for a number of base env steps and evaluates the deterministic policy on held-out episodes at
given checkpoints.
"""

from __future__ import annotations

from collections.abc import Sequence
from copy import deepcopy
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv

from meta.envs import WEIGHT_LOGIT_BOUND, mixture_actions, softmax
from skilllib.downstream import CheckpointCurve, run_episodes
from skilllib.errors import InvalidInputError
from skilllib.seeding import seed_everything

__all__ = ["DOWNSTREAM_MODES", "DownstreamMetaEnv", "DownstreamMetaVecEnv", "latent_grid",
           "load_downstream_master", "make_task",
           "primitive_coverage", "top_two_latent", "train_master"]

DOWNSTREAM_MODES = ("select", "weights", "latent", "grid", "latent-flat")


def latent_grid(skills, K: int | None = None) -> list[tuple[int, int, int]]:
    """Every distinct latent z_{i,j,k} of the library as a ``latent-flat`` action (i, j, k):
    the primitives (i, i, 0) and, for each unordered pair i < j, the transitional skills
    k = 1 … K − 1 (z_{j,i,K−k} is the same z; K the library's unless given)."""
    n, K = skills.num_skills, skills.K if K is None else int(K)
    return [(i, i, 0) for i in range(n)] + [(i, j, k) for i in range(n)
                                             for j in range(i + 1, n) for k in range(1, K)]


def make_task(task_id: str, skills):
    """The task ``task_id`` (unwrapped) over the env ``skills`` were trained on, made from their
    manifest's env spec; a library of another env than the task's is a ``ValueError``."""
    import importlib
    import inspect

    from skilllib.envs import env_spec

    module, _, bare = task_id.rpartition(":")
    if module:  # gymnasium's module:Name-vN form: the module registers the task
        importlib.import_module(module)
    entry = gym.spec(bare).entry_point
    cls = gym.envs.registration.load_env_creator(entry) if isinstance(entry, str) else entry
    params = inspect.signature(cls).parameters
    takes_env = "env" in params or any(p.kind is p.VAR_KEYWORD for p in params.values())
    # a subclass whose own __init__ does not pass ``env`` on runs its class's env, checked below
    task = (gym.make(task_id, env=skills.env_spec.to_json()) if takes_env
            else gym.make(task_id)).unwrapped
    own = type(task).env or getattr(type(task), "env_key", "")
    if own:
        wanted = env_spec(own, check=False).gym_id
        if wanted != skills.env_spec.gym_id:
            task.close()
            raise InvalidInputError(f"{task_id} runs on {wanted}, {skills.label} was trained on "
                                    f"{skills.env_spec.gym_id}: a library of another env")
    return task


def top_two_latent(weights: np.ndarray) -> np.ndarray:
    """``(1 − m)·ω_i + m·ω_j`` for the two largest weights w_i ≥ w_j, ``m = w_j / (w_i + w_j)``
    (rows of (B, N) weights on the simplex)."""
    weights = np.atleast_2d(weights)
    order = np.argsort(-weights, axis=1, kind="stable")
    i, j = order[:, 0], order[:, 1]
    rows = np.arange(len(weights))
    wi, wj = weights[rows, i], weights[rows, j]
    m = wj / np.maximum(wi + wj, 1e-12)
    z = np.zeros_like(weights, dtype=np.float32)
    z[rows, i] = 1.0 - m
    z[rows, j] += m
    return z


class DownstreamMetaEnv(gym.Env):
    """A master's view of a downstream task over a skill set (module docstring)."""

    metadata = {"render_modes": []}  # noqa: RUF012

    def __init__(self, skills, task_id: str, mode: str = "weights", hold: int = 10,
                 K: int | None = None):
        if mode not in DOWNSTREAM_MODES:
            raise InvalidInputError(f"unknown mode {mode!r}; known: {', '.join(DOWNSTREAM_MODES)}")
        if int(hold) != hold or hold < 1:
            raise InvalidInputError(f"hold must be an integer >= 1, got {hold!r}")
        self.skills, self.task_id, self.mode, self.hold = skills, task_id, mode, int(hold)
        # the task runs the env the skills were trained on: the library's own spec
        self.task = make_task(task_id, skills)
        self.base_dim = self.task.base_dim
        if self.base_dim != skills.obs_dim:
            raise InvalidInputError(f"{task_id} observes {self.base_dim} base dims, {skills.label} "
                                    f"takes {skills.obs_dim}: a library of another env")
        n = skills.num_skills
        self.K = skills.K if K is None else int(K)
        self.observation_space = self.task.observation_space
        if mode == "select":
            self.action_space = gym.spaces.Discrete(n)
        elif mode == "grid":
            self.grid = latent_grid(skills, self.K)
            self.action_space = gym.spaces.Discrete(len(self.grid))
        elif mode == "latent-flat":
            self.action_space = gym.spaces.MultiDiscrete([n, n, self.K + 1])
        else:
            self.action_space = gym.spaces.Box(-WEIGHT_LOGIT_BOUND, WEIGHT_LOGIT_BOUND, (n,),
                                               dtype=np.float32)
        self._eye = np.eye(n, dtype=np.float32)
        self._rng = np.random.default_rng(0)

    def latent(self, action) -> tuple[str, np.ndarray]:
        """The decision as ``("latent", z)`` or ``("weights", w)``, each (1, N)."""
        if self.mode == "select":
            return "latent", self._eye[[int(np.asarray(action).reshape(-1)[0])]]
        if self.mode in ("latent-flat", "grid"):
            flat = np.asarray(action).reshape(-1)
            i, j, k = self.grid[int(flat[0])] if self.mode == "grid" else (int(a) for a in flat)
            z = (1 - k / self.K) * self._eye[i] + (k / self.K) * self._eye[j]
            return "latent", z[None].astype(np.float32)
        w = softmax(np.clip(np.asarray(action, np.float64).reshape(1, -1), -WEIGHT_LOGIT_BOUND,
                            WEIGHT_LOGIT_BOUND)).astype(np.float32)
        return ("weights", w) if self.mode == "weights" else ("latent", top_two_latent(w))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._rng = np.random.default_rng([int(seed), 0xD0])
        self._obs, info = self.task.reset(seed=seed)
        return self._obs, info

    def step(self, action):
        return self.step_batch([self], [action])[0]

    @staticmethod
    def step_batch(envs: Sequence[DownstreamMetaEnv], actions) -> list[tuple]:
        """One decision in each of ``envs`` (of one skill set, mode and hold), held in lockstep:
        each base step runs the skills once for every env still inside its hold. Each env's
        ``step`` result, in order (``step`` is this with one env; a batch's figures match it up
        to the float rounding of batched inference)."""
        first = envs[0]
        for env in envs[1:]:
            if env.skills is not first.skills or (env.mode, env.hold) != (first.mode, first.hold):
                raise InvalidInputError("step_batch: every env must share one skill set, mode "
                                        "and hold")
        decided = [env.latent(a) for env, a in zip(envs, actions)]
        kind, values = decided[0][0], np.concatenate([v for _, v in decided])
        totals = np.zeros(len(envs))
        ended: list[list] = [[] for _ in envs]  # [target, succeeded] of each segment that ended
        last: list[tuple] = [(False, False, {})] * len(envs)
        live = np.ones(len(envs), dtype=bool)
        for _ in range(first.hold):
            rows = np.flatnonzero(live)
            if rows.size == 0:
                break
            base = np.stack([envs[r]._obs[: first.base_dim] for r in rows])
            env_actions = mixture_actions(first.skills, base, kind, values[rows],
                                          [envs[r]._rng for r in rows],
                                          discrete_mixture="argmax")
            for r, env_action in zip(rows, env_actions):
                env = envs[r]
                env._obs, reward, terminated, truncated, info = env.task.step(env_action)
                totals[r] += reward
                last[r] = (terminated, truncated, info)
                if "segment_success" in info:
                    ended[r].append([info["target"], info["segment_success"]])
                if terminated or truncated:
                    live[r] = False
        return [(env._obs, float(total), terminated, truncated, {**info, "segments_ended": seg})
                for env, total, (terminated, truncated, info), seg
                in zip(envs, totals, last, ended)]

    def close(self) -> None:
        self.task.close()


class DownstreamMetaVecEnv(DummyVecEnv):
    """SB3's ``DummyVecEnv`` over DownstreamMetaEnvs of one skill set, mode and hold, stepped
    together (:meth:`DownstreamMetaEnv.step_batch`: one skills call per base step for every env,
    not one per env); resets, seeds and the step's ``info`` as DummyVecEnv's."""

    def step_wait(self):
        results = DownstreamMetaEnv.step_batch(self.envs, self.actions)
        for i, (obs, reward, terminated, truncated, info) in enumerate(results):
            self.buf_rews[i], self.buf_infos[i] = reward, info
            self.buf_dones[i] = terminated or truncated
            info["TimeLimit.truncated"] = truncated and not terminated
            if self.buf_dones[i]:
                info["terminal_observation"] = obs
                obs, self.reset_infos[i] = self.envs[i].reset()
            self._save_obs(i, obs)
        return (self._obs_from_buf(), np.copy(self.buf_rews), np.copy(self.buf_dones),
                deepcopy(self.buf_infos))


def primitive_coverage(skills, task_id: str, seeds: Sequence[int], hold: int = 10
                       ) -> dict[str, Any]:
    """What a library holds for a task: each primitive run alone (a ``select`` master that
    always picks it) on the episodes of ``seeds``, and the share of the segments of each
    target it succeeds on. ``{"targets": [str], "per_primitive": [[share per target] per
    primitive], "best": [max over primitives per target], "segments": [count per target],
    "labels": [a readable name per target], "episodes", "success": [each primitive's mean
    episode success]}``;
    a target no primitive ever met in a segment has share None. A target whose best share is
    low is one no skill of the library performs by itself (only a mixture, a transitional
    skill or a sequence could)."""
    task = make_task(task_id, skills)
    targets = [str(t) for t in task.targets]
    names = getattr(task, "MODES", None)  # a target that indexes named modes
    per_primitive, counts, alone = [], None, []
    for i in range(skills.num_skills):
        result = run_episodes(lambda: DownstreamMetaEnv(skills, task_id, "select", hold),
                              lambda obs, i=i: np.full(len(obs), i), seeds)
        won = {t: [] for t in targets}
        for episode in result["segments"]:
            for target, succeeded in episode:
                won[str(target)].append(bool(succeeded))
        per_primitive.append([float(np.mean(won[t])) if won[t] else None for t in targets])
        alone.append(float(np.mean(result["success"])))
        counts = [len(won[t]) for t in targets] if counts is None else counts
    best = [max((row[k] for row in per_primitive if row[k] is not None), default=None)
            for k in range(len(targets))]
    return {"targets": targets, "per_primitive": per_primitive, "best": best,
            "segments": counts, "labels": [names[int(t)] if names else t for t in targets],
            "episodes": len(seeds), "success": alone}


def train_master(skills, task_id: str, mode: str, budget_steps: int, checkpoints: Sequence[int],
                 seed: int, eval_seeds: Sequence[int], hold: int = 10,
                 out_dir: str | Path | None = None, learner: str = "ppo",
                 validation_seeds: Sequence[int] = (), schedule_steps: int | None = None,
                 **settings: Any) -> dict[str, Any]:
    """A master over ``skills`` on ``task_id`` trained by ``learner`` (``meta.learners``:
    ppo, dqn for select, sac for weights / latent; ``settings`` override its
    :data:`~meta.learners.MASTER_LEARNERS` entry; an off-policy learner's random warm-up is at
    most a fifth of the budget's decisions) for at most ``budget_steps`` base env steps;
    the deterministic policy's held-out success and return on ``eval_seeds`` at every
    checkpoint (base steps; those at or past the end of training are the final policy's), each
    episode's success beside the mean. ``validation_seeds``: episodes of the training seed's
    own, on which the final policy is also evaluated (to choose among masters without the
    held-out ones). With ``out_dir`` the policy is exported to ONNX there (``export.json``, kind
    meta) and its final figures are measured through it. Returns ``{"curve": [...], "model",
    "act", "trained_steps", "validation"}``, ``act`` the final deterministic policy on a batch
    of raw task observations (normalised inside where the learner normalises; through
    onnxruntime where exported).

    ``schedule_steps`` < ``budget_steps``: a master trained on past its budget. It trains the
    budget's run first (``schedule_steps`` base steps, its warm-up and DQN's epsilon decay those
    of that budget), measured at its checkpoints as that run would be (through torch: without
    ``out_dir``, as the budget's run's without), then trains on from where it stands (epsilon
    at its floor) to ``budget_steps``."""
    from meta.learners import build_learner, check_learner, obs_normalizer, policy_act, settings_of

    check_learner(learner, mode)
    schedule = int(budget_steps if schedule_steps is None else schedule_steps)
    if not 0 < schedule <= int(budget_steps):
        raise InvalidInputError(f"schedule_steps must be in (0, budget_steps = {budget_steps}], "
                                f"got {schedule_steps!r}")
    given = settings
    settings = settings_of(learner, settings)
    if "learning_starts" in settings and "learning_starts" not in given:
        # a short budget (a smoke run, a test) still learns: random choices for at most the
        # first fifth of its decisions
        settings["learning_starts"] = min(int(settings["learning_starts"]),
                                          max(1, schedule // int(hold) // 5))
    n_envs = int(settings["n_envs"])
    rollout = int(settings["n_steps"]) * n_envs if learner == "ppo" else n_envs

    def whole(steps: int) -> int:  # decisions in whole rollouts (vector steps), at least one
        return max(rollout, int(steps) // hold // rollout * rollout)

    decisions = whole(schedule)  # the budget's run ...
    more = whole(budget_steps) - decisions if schedule < int(budget_steps) else 0  # ... then on
    seed_everything(seed)
    model, env = build_learner(learner, lambda: DownstreamMetaEnv(skills, task_id, mode, hold),
                               seed, settings, DownstreamMetaVecEnv)

    def evaluate_act(act, seeds) -> dict[str, Any]:
        result = run_episodes(lambda: DownstreamMetaEnv(skills, task_id, mode, hold), act,
                              seeds)
        return {"success": float(np.mean(result["success"])),
                "return": float(np.mean(result["return"])),
                "episode_success": [float(x) for x in result["success"]]}

    def evaluate(m) -> dict[str, Any]:
        return evaluate_act(policy_act(m, env), eval_seeds)

    # whole rollouts (whole vector steps off-policy), at most the budget: the trained model has
    # used no more base steps than it is reported at; checkpoints before the end are evaluated
    # as training passes them
    end = decisions * hold
    callback = CheckpointCurve(evaluate, [c for c in checkpoints if c < end], hold)
    model.learn(decisions, callback=callback)
    if more:
        # the budget's run is over, as it would end alone: the checkpoints it would measure on
        # its final policy are measured now; then on, from where it stands, with epsilon at its
        # floor (DQN's schedule spans the budget's run, not the whole)
        callback.points += [{"steps": c, **evaluate(model)} for c in checkpoints
                            if end <= c <= schedule]
        if learner == "dqn":
            floor = float(model.exploration_final_eps)
            model.exploration_schedule = lambda _progress: floor
        end = (decisions + more) * hold
        callback.pending = sorted(c for c in checkpoints if schedule < c < end)
        model.learn(more, callback=callback, reset_num_timesteps=False)
    final = [c for c in checkpoints if c >= end and (not more or c > schedule)]
    normalizer = obs_normalizer(env)
    act = policy_act(model, env)
    if out_dir is not None:
        # the final policy is evaluated as it ships, through onnxruntime, so that its published
        # figures are exactly what --evaluate-only finds (torch and onnxruntime differ by ~1e-6,
        # which a 1000-step MuJoCo rollout amplifies)
        import onnxruntime as ort

        from export.meta import export_master

        meta_env = getattr(env, "venv", env).envs[0]  # under VecNormalize, its inner env
        fields = {
            "mode": mode, "task": {"name": "downstream", "id": task_id}, "hold": hold,
            "K": meta_env.K, "horizon": meta_env.task.horizon,
            "observation": ["task"],
            "downstream": {"task": task_id, "mode": mode, "budget_steps": int(budget_steps)},
            "skills": {"name": skills.name, "version": skills.version,
                       "policy_sha256": skills.manifest["files"]["policy.onnx"]["sha256"]},
            "training": {"algorithm": learner, "steps": int(model.num_timesteps) * hold,
                         "decisions": int(model.num_timesteps), "seed": seed,
                         learner: dict(settings), "n_envs": n_envs}}
        export_master(model, out_dir, fields, normalizer)
        session = ort.InferenceSession(str(Path(out_dir) / "policy.onnx"),
                                       providers=["CPUExecutionProvider"])

        def act(obs):
            return session.run(None, {"obs": np.asarray(obs, np.float32)})[0]

    points = callback.points + [{"steps": c, **evaluate_act(act, eval_seeds)} for c in final]
    validation = evaluate_act(act, validation_seeds) if len(validation_seeds) else None
    if out_dir is not None:
        import json

        path = Path(out_dir) / "export.json"
        info = json.loads(path.read_text())
        info["training"]["curve"] = points
        info["metrics"] = {"heldout_episodes": len(eval_seeds),
                           "heldout_success": points[-1]["success"],
                           "heldout_return": points[-1]["return"], "evaluated_by": "onnxruntime"}
        if validation is not None:
            info["metrics"]["validation_success"] = validation["success"]
        path.write_text(json.dumps(info, indent=2, sort_keys=True))
    env.close()
    return {"curve": points, "model": model, "act": act, "validation": validation,
            "trained_steps": int(model.num_timesteps) * hold}


def load_downstream_master(library, name: str, version, skills):
    """The downstream master ``name@version`` of ``library``: ``(manifest, act)``, ``act``
    mapping a batch of task observations to decisions through onnxruntime. Refused with
    :class:`~skilllib.errors.ManifestError` unless it is a downstream master trained on the
    very skill set ``skills`` (name, version and policy file)."""
    import onnxruntime as ort

    from meta.library import check_trained_on
    from skilllib.errors import ManifestError

    manifest, blobs = library.read_files(name, version)
    label = f"{name}@{manifest['version']}"
    if manifest["kind"] != "meta" or "downstream" not in manifest:
        raise ManifestError(f"{label} is no downstream master")
    check_trained_on(label, manifest, skills)
    session = ort.InferenceSession(blobs["policy.onnx"], providers=["CPUExecutionProvider"])

    def act(obs: np.ndarray) -> np.ndarray:
        return session.run(None, {"obs": np.asarray(obs, dtype=np.float32)})[0]

    return manifest, act
