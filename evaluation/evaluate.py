"""Evaluate an LTS skill set against its DIAYN baseline: every Table 1 cell of one env.

``evaluate`` runs the trials on an executor, judges the ending segments against references of
each primitive run alone, and returns a JSON-ready report: every record (so the report can be
re-judged without re-running, :func:`judge_records`), success rates with Wilson 95% intervals
beside the paper's values, judge purity (cells below 0.9 flagged), diversity and transition
curves.
"""

from __future__ import annotations

from dataclasses import asdict
from itertools import combinations
from typing import Any

import numpy as np

from evaluation.diversity import diversity, transition_curve, wilson_interval
from evaluation.executors import run_chunks
from evaluation.judge import SpectralJudge
from evaluation.paper import PAPER_TABLE1
from evaluation.transition import (
    CONTROLLERS,
    TrialConfig,
    make_chunks,
    reference_segments,
    run_trial_chunk,
)
from skilllib.envs import env_info
from skilllib.store import SkillLibrary

__all__ = ["PURITY_FLOOR", "evaluate", "judge_records", "summarise_cells"]

PURITY_FLOOR = 0.9
TSNE_POINTS_PER_SKILL = 120


def _check_sets(sets: dict[str, Any]) -> None:
    (a, first), *rest = sets.items()
    for b, other in rest:
        if other.num_skills != first.num_skills:
            raise ValueError(f"skill set {first.label} has N={first.num_skills} but its "
                             f"baseline {other.label} has N={other.num_skills}")
        if other.manifest["env"]["key"] != first.manifest["env"]["key"]:
            raise ValueError(f"skill set {first.label} is for {first.manifest['env']['key']} "
                             f"but {other.label} is for {other.manifest['env']['key']}")


def judge_records(records: list[dict], references: dict[str, dict], n_skills: int,
                  random_state: int = 0) -> dict[str, float]:
    """Label every record with the judge of its algorithm's references; returns purities."""
    purity = {}
    for algorithm, ref in references.items():
        judge = SpectralJudge(n_skills, random_state=random_state)
        judge.fit(np.asarray(ref["features"]), np.asarray(ref["labels"]))
        mine = [r for r in records if r["algorithm"] == algorithm and r["complete"]]
        labels = judge.label(np.asarray([r["features"] for r in mine])) if mine else []
        for record, label in zip(mine, labels):
            record["label"] = int(label)
        purity[algorithm] = float(judge.purity)
    for record in records:
        if not record["complete"]:
            record["label"] = -1
        record["success"] = bool(record["label"] == record["target"])
    return purity


def summarise_cells(records: list[dict], purity: dict[str, float], env: str) -> list[dict]:
    """Success % per (algorithm, controller) with Wilson 95% intervals and the paper's value."""
    cells = []
    for algorithm in purity:
        for controller in CONTROLLERS:
            mine = [r for r in records
                    if r["algorithm"] == algorithm and r["controller"] == controller]
            if not mine:
                continue
            wins = sum(r["success"] for r in mine)
            low, high = wilson_interval(wins, len(mine))
            cells.append({
                "algorithm": algorithm, "controller": controller, "trials": len(mine),
                "successes": wins, "success_pct": 100.0 * wins / len(mine),
                "wilson95_pct": [100.0 * low, 100.0 * high],
                "paper_pct": PAPER_TABLE1.get(env, {}).get(algorithm, {}).get(controller),
                "judge_purity": purity[algorithm],
                "unreliable": purity[algorithm] < PURITY_FLOOR,
                "mean_final_target_posterior": float(np.mean(
                    [r["final_posterior"][r["target"]] for r in mine])),
            })
    return cells


def _feature_names(env: str, dims: list[int]) -> list[str]:
    """Readable names of feature dims: the registry's where it names them, else obs[d]."""
    info = env_info(env)
    known = dict(zip(info.feature_dims, info.feature_names))
    return [known.get(d, f"obs[{d}]") for d in dims]


def _tsne_sample(states: list[np.ndarray], rng: np.random.Generator) -> list[list]:
    out = []
    for skill_states in states:
        take = rng.choice(len(skill_states), min(TSNE_POINTS_PER_SKILL, len(skill_states)),
                          replace=False)
        out.append(np.round(skill_states[np.sort(take)], 5).tolist())
    return out


def evaluate(
    library_root: str,
    skills: dict[str, tuple[str, int | str | None]],
    masters: dict[str, tuple[str, int | str | None] | None] | None = None,
    config: TrialConfig | None = None,
    executor: str = "process",
    workers: int | None = None,
    address: str | None = None,
    curve_pairs: int | None = None,
    progress: str | None = None,
) -> dict[str, Any]:
    """Every Table 1 cell for ``skills`` ({"lts": (name, version), "diayn": ...}) in one env.

    ``progress`` labels a progress bar over the trial chunks (None: no bar).
    """
    config = config or TrialConfig()
    lib = SkillLibrary(library_root, read_only=True)
    sets = {alg: lib.load(name, version) for alg, (name, version) in skills.items()}
    _check_sets(sets)
    masters = masters or {}
    master_refs = {}
    for alg, ref in masters.items():
        if ref is not None:
            master_refs[alg] = (ref[0], lib.resolve(ref[0], ref[1]))
    first = next(iter(sets.values()))
    n, env = first.num_skills, first.manifest["env"]["key"]
    chunks = []
    for alg, s in sets.items():
        chunks += make_chunks(library_root, (s.name, s.version), alg, master_refs.get(alg), n,
                              config)
    records = [r for chunk in run_chunks(run_trial_chunk, chunks, executor, workers, address,
                                                  progress)
               for r in chunk]
    references, div, curves, tsne = {}, {}, {}, {}
    rng = np.random.default_rng(config.seed)
    pairs = list(combinations(range(n), 2))[: curve_pairs or None]
    for alg, s in sets.items():
        ref = reference_segments(s, config)
        references[alg] = {"features": ref["features"].tolist(), "labels": ref["labels"].tolist()}
        div[alg] = {**diversity(ref["feature_values"]),
                    "feature_values": [np.round(v[::5], 5).tolist() for v in ref["feature_values"]]}
        curves[alg] = [transition_curve(s, i, j, config.K, seed=config.seed + 31,
                                        feature_dims=config.dims(s)) for i, j in pairs]
        tsne[alg] = _tsne_sample(ref["states"], rng)
    purity = judge_records(records, references, n)
    smoothness = {alg: float(np.mean([c["largest_relative_jump"][0] for c in cs]))
                  for alg, cs in curves.items()}
    return {
        "env": env,
        "config": asdict(config),
        "executor": executor,
        "libraries": {alg: {"name": s.name, "version": s.version,
                            "algorithm": s.manifest["algorithm"],
                            "training_steps": s.manifest["training"]["steps"],
                            "feature_dims": config.dims(s),
                            "feature_names": _feature_names(env, config.dims(s)),
                            "master": None if alg not in master_refs else
                            {"name": master_refs[alg][0], "version": master_refs[alg][1]}}
                      for alg, s in sets.items()},
        "n_skills": n,
        "cells": summarise_cells(records, purity, env),
        "judge_purity": purity,
        "diversity": div,
        "transition_curves": curves,
        "smoothness": smoothness,
        "tsne_states": tsne,
        "references": references,
        "records": records,
    }
