"""Transition trials of the Table 1 protocol, batched, and the references the judge needs.

A trial is an ordered pair (i, j), i ≠ j, and a seed: reset(seed); primitive ω_i for ``warmup``
steps; the controller then has ``horizon`` steps; the last ``window`` steps are the ending
segment, split into ``sub_windows`` sub-windows of ``segment`` steps, each judged alone. A trial
succeeds when every sub-window is labelled j (the ending "keeps the same label" as the target
skill's own); an episode that terminates before the horizon fails. The judge's references are
``segment``-step windows of each primitive run alone. All trials of one chunk run in one
lockstep vector env (one batched ONNX call per base step). :func:`run_trial_chunk` is the single
task function that the serial, process and Ray executors all run; it takes and returns plain
data.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from itertools import permutations
from typing import Any

import numpy as np

from evaluation.segments import ending_segment, segment_features, windows
from meta import (
    MasterController,
    RandomController,
    SkillMetaEnv,
    SkillMetaVecEnv,
    SmoothController,
    TransitionTask,
    load_master,
)
from meta.library import load_master_export
from skilllib.errors import InvalidInputError
from skilllib.parallel import Job, LibraryPart
from skilllib.rollout import rollout_latents
from skilllib.store import SkillLibrary

__all__ = [
    "CONTROLLERS",
    "MODES",
    "TrialConfig",
    "make_chunks",
    "reference_segments",
    "run_trial_chunk",
    "run_trial_job",
    "trial_jobs",
]

CONTROLLERS = ("random", "smooth", "master")
MODES = {"lts": "latent", "diayn": "weights"}


@dataclass(frozen=True)
class TrialConfig:
    """The Table 1 protocol's numbers."""

    n_trials: int = 100
    """seeds per ordered pair and cell"""
    warmup: int = 200
    """base steps of the start primitive before the controller takes over"""
    horizon: int = 500
    """base steps under the controller"""
    window: int = 100
    """base steps of the ending segment"""
    sub_windows: int = 2
    """sub-windows the ending segment is split into; each must carry the target's label"""
    hold: int = 50
    """base steps per controller decision"""
    K: int = 10
    """latent steps along a path (the paper's 0.1)"""
    reference_episodes: int = 10
    """episodes of each primitive run alone for the judge's references"""
    seed: int = 0
    """first seed; trial seeds are derived from it, shared by every cell"""
    feature_dims: tuple[int, ...] | None = None
    """observation dims whose window mean and std are the judge's features (None: the env's)"""

    def __post_init__(self) -> None:
        for name in ("n_trials", "horizon", "window", "hold", "K", "reference_episodes"):
            if getattr(self, name) <= 0:
                raise InvalidInputError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.warmup < 0:
            raise InvalidInputError(f"warmup must be >= 0, got {self.warmup!r}")
        if self.window > self.horizon:
            raise InvalidInputError(f"window={self.window} is longer than horizon={self.horizon}")
        if self.sub_windows <= 0 or self.window % self.sub_windows:
            raise InvalidInputError(f"sub_windows={self.sub_windows} must divide window={self.window}")
        if self.segment < 2:
            raise InvalidInputError(f"sub-windows of {self.segment} step have no spread to judge")

    @property
    def segment(self) -> int:
        """Base steps of one sub-window, and of every reference segment."""
        return self.window // self.sub_windows

    def dims(self, skills) -> list[int]:
        """The feature dims used for ``skills``: this config's, else its env spec's."""
        if self.feature_dims is not None:
            return list(self.feature_dims)
        return list(skills.env_spec.feature_dims)

    def trial_seed(self, pair_index: int, trial: int) -> int:
        return self.seed + 100_003 * pair_index + trial


def make_chunks(library_root: str, skills_ref: tuple[str, int], algorithm: str,
                meta_ref: tuple[str, int] | dict | None, n_skills: int, config: TrialConfig,
                controllers=CONTROLLERS) -> list[dict[str, Any]]:
    """One plain-data task per (controller, ordered pair), each holding its trials' seeds.

    ``meta_ref`` is a published meta entry ``(name, version)``, or ``{"folder": path}`` of a
    master's export not yet published (the shipping command measures it before it publishes).
    """
    chunks = []
    pairs = list(permutations(range(n_skills), 2))
    for controller in controllers:
        if controller == "master" and meta_ref is None:
            continue
        for p, (i, j) in enumerate(pairs):
            chunks.append({
                "library_root": str(library_root), "skills": list(skills_ref),
                "algorithm": algorithm,
                "meta": meta_ref if meta_ref is None or isinstance(meta_ref, dict)
                else list(meta_ref),
                "controller": controller, "start": i, "target": j,
                "seeds": [config.trial_seed(p, t) for t in range(config.n_trials)],
                "config": asdict(config),
            })
    return chunks


def trial_jobs(chunks: list[dict[str, Any]]) -> list[Job]:
    """The chunks as executor jobs, each reading only the library versions it runs (its skills,
    a published master) and an unpublished master's folder: what a Ray worker needs."""
    jobs = []
    for chunk in chunks:
        refs = [tuple(chunk["skills"])]
        reads: dict[str, Any] = {}
        if isinstance(chunk["meta"], list):
            refs.append(tuple(chunk["meta"]))
        elif isinstance(chunk["meta"], dict):
            reads["master_folder"] = chunk["meta"]["folder"]
        reads["library_root"] = LibraryPart(chunk["library_root"], refs)
        jobs.append(Job(run_trial_job, {"chunk": chunk}, reads))
    return jobs


def run_trial_job(chunk: dict[str, Any], library_root: str,
                  master_folder: str | None = None) -> list[dict[str, Any]]:
    """:func:`run_trial_chunk` over the worker's own copies of what the chunk reads."""
    chunk = {**chunk, "library_root": library_root}
    if master_folder is not None:
        chunk["meta"] = {"folder": master_folder}
    return run_trial_chunk(chunk)


def _controllers(kind: str, mode: str, skills, config: TrialConfig, seeds, meta_ref, lib):
    n = skills.num_skills
    if kind == "random":
        return [RandomController(mode, n, config.K, seed=s) for s in seeds]
    if kind == "smooth":
        return [SmoothController(mode, n, config.K, config.hold, config.horizon, config.window)
                for _ in seeds]
    if isinstance(meta_ref, dict):  # a master's export folder, not yet published
        return load_master_export(meta_ref["folder"], skills)
    return load_master(lib, meta_ref[0], meta_ref[1], skills)


def run_trial_chunk(chunk: dict[str, Any]) -> list[dict[str, Any]]:
    """Run every trial of one chunk; a record per trial with its ending-segment features."""
    config = TrialConfig(**chunk["config"])
    lib = SkillLibrary(chunk["library_root"], read_only=True)
    skills = lib.load(chunk["skills"][0], chunk["skills"][1])
    mode = MODES[chunk["algorithm"]]
    i, j, seeds = chunk["start"], chunk["target"], chunk["seeds"]
    controllers = _controllers(chunk["controller"], mode, skills, config, seeds, chunk["meta"], lib)
    arrive = False  # random and smooth choose every decision themselves
    if isinstance(controllers, MasterController):
        mode = controllers.mode  # a master acts in the mode it was trained in (latent or path)
        arrive = bool(controllers.manifest.get("task", {}).get("arrive", False))  # as trained
    task = {"warmup": config.warmup, "window": config.window, "arrive": arrive}
    envs = [SkillMetaEnv(skills, TransitionTask(i, j, **task), mode,
                         hold=config.hold, K=config.K, horizon=config.horizon, record=True)
            for _ in seeds]
    vec = SkillMetaVecEnv(envs, auto_reset=False)
    vec.seed_each(seeds)
    obs = vec.reset()
    if not isinstance(controllers, MasterController):
        for c, env in zip(controllers, envs):
            c.reset(env.task)
    trajectories = [[] for _ in seeds]
    posteriors = [None] * len(seeds)
    done = np.zeros(len(seeds), dtype=bool)
    while not done.all():
        if isinstance(controllers, MasterController):
            actions = controllers.act_batch(obs)
        else:
            actions = np.stack([c.act(o) for c, o in zip(controllers, obs)])
        obs, _, dones, infos = vec.step(actions)
        for b, info in enumerate(infos):
            if not done[b] and not info.get("frozen"):
                trajectories[b].append(info["base_observations"])
                posteriors[b] = info["posterior"]
        done |= dones
    feature_dims = config.dims(skills)
    records = []
    for b, seed in enumerate(seeds):
        trajectory = np.concatenate(trajectories[b])
        # an episode that terminated before the horizon (a fallen CartPole) fails
        complete = len(trajectory) == config.horizon
        features = None
        if complete:
            ending = ending_segment(trajectory, config.window)
            features = np.round(segment_features(windows(ending, config.segment), feature_dims),
                                6).tolist()
        record = {
            "algorithm": chunk["algorithm"], "controller": chunk["controller"],
            "library": f"{skills.name}@{skills.version}", "start": i, "target": j, "seed": seed,
            "base_steps": len(trajectory), "complete": bool(complete),
            "features": features,
            "final_posterior": [round(float(q), 6) for q in posteriors[b]],
        }
        if b == 0 and chunk["controller"] == "smooth":  # traces for Fig. 3 and Fig. 8
            record["feature_trace"] = trajectory[::2, feature_dims].round(4).tolist()
            if i == 0 and j in (1, 2):
                record["state_trace"] = trajectory[::10].round(4).tolist()
        records.append(record)
    vec.close()
    return records


def reference_segments(skills, config: TrialConfig) -> dict[str, Any]:
    """Segments of each primitive run alone: ``segment``-step windows after the warmup.

    Only whole windows of live steps count; a skill whose every episode ends before one has no
    references (the judge can then never name it). Also returns the primitive rollouts' feature
    values and states per skill (for diversity and plots), and per skill the std of each feature
    within each episode's judged window (``episode_feature_std``, (episodes, F); NaN for an
    episode that ends before its window): a primitive that holds still at a different place in
    every episode varies over the pooled values, not within an episode.
    """
    n = skills.num_skills
    length = config.warmup + config.horizon
    rollouts = rollout_latents(skills.act, skills.env_spec,
                               np.eye(n, dtype=np.float32), config.reference_episodes,
                               seed=config.seed + 7_000_000, horizon=length)
    dims = config.dims(skills)
    features, labels, values, states, episode_std = [], [], [], [], []
    for i in range(n):
        per_skill, stds = [], []
        for e in range(config.reference_episodes):
            alive = rollouts.alive[i, e]
            trajectory = rollouts.observations[i, e][alive]
            segs = windows(trajectory, config.segment, start=config.warmup)
            if len(segs):
                features.append(segment_features(segs, dims))
                labels += [i] * len(segs)
            judged = trajectory[config.warmup:]
            stds.append(judged[:, dims].std(axis=0) if len(judged) > 1
                        else np.full(len(dims), np.nan))
            per_skill.append(judged if len(trajectory) > config.warmup else trajectory)
        skill_states = np.concatenate(per_skill)
        values.append(skill_states[:, dims])
        states.append(skill_states)
        episode_std.append(np.stack(stds))
    return {
        "features": np.concatenate(features) if features else np.zeros((0, 2 * len(dims))),
        "labels": np.asarray(labels, dtype=np.int64),
        "feature_values": values,
        "episode_feature_std": episode_std,
        "states": states,
        "live_steps": rollouts.alive.sum(axis=2),  # (N, episodes) of warmup + horizon steps
    }
