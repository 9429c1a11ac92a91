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
from evaluation.judge import JUDGE_PROTOCOL, NO_SKILL, TooFewReferences, make_judge
from evaluation.paper import PAPER_TABLE1
from evaluation.transition import (
    CONTROLLERS,
    TrialConfig,
    make_chunks,
    reference_segments,
    trial_jobs,
)
from skilllib.errors import InvalidInputError
from skilllib.parallel import Executor, run_jobs
from skilllib.quality import transition_quality
from skilllib.store import SkillLibrary

__all__ = ["PURITY_FLOOR", "ablation_cells", "evaluate", "judge_records", "judged_cells",
           "summarise_cells"]

PURITY_FLOOR = 0.9
TSNE_POINTS_PER_SKILL = 120


def _check_sets(sets: list) -> None:
    """Every skill set (LTS, baseline, each seed) has the first one's N and env."""
    first, *rest = sets
    for other in rest:
        if other.num_skills != first.num_skills:
            raise InvalidInputError(f"skill set {first.label} has N={first.num_skills} but its "
                                    f"baseline {other.label} has N={other.num_skills}")
        mine, theirs = first.env_spec, other.env_spec
        if (mine.key, mine.gym_id) != (theirs.key, theirs.gym_id):
            raise InvalidInputError(f"skill set {first.label} is for {mine.key} ({mine.gym_id}) but "
                                    f"{other.label} is for {theirs.key} ({theirs.gym_id})")


def _library_label(skills) -> str:
    return f"{skills.name}@{skills.version}"


def judge_records(records: list[dict], references: dict[str, dict], n_skills: int,
                  random_state: int = 0, judge: str = "inductive") -> dict[str, float]:
    """Label every record with the judge of its library's references; returns their purities.

    ``references`` maps a library label ``name@version`` to its reference features and labels.
    Each record gets ``labels`` (one per sub-window) and ``success``: complete (it ran the whole
    horizon) and every sub-window labelled with the target.
    """
    purity = {}
    for library, ref in references.items():
        judged = make_judge(judge, n_skills, random_state=random_state)
        mine = [r for r in records if r["library"] == library and r["complete"]]
        try:
            judged.fit(np.asarray(ref["features"]), np.asarray(ref["labels"]))
        except TooFewReferences:
            # skills that never run a whole segment: nothing can be named, every trial fails
            for record in mine:
                record["labels"] = [NO_SKILL] * len(record["features"])
            purity[library] = 0.0
            continue
        if mine:
            width = len(mine[0]["features"])
            flat = np.concatenate([np.asarray(r["features"], np.float64) for r in mine])
            labels = judged.label(flat).reshape(len(mine), width)
            for record, row in zip(mine, labels):
                record["labels"] = [int(x) for x in row]
        purity[library] = float(judged.purity)
    for record in records:
        if not record["complete"]:
            record["labels"] = []
        record["success"] = bool(record["complete"] and record["labels"] and all(
            label == record["target"] for label in record["labels"]))
    return purity


def summarise_cells(records: list[dict], purity: dict[str, float], env: str) -> list[dict]:
    """Success % per (algorithm, controller), pooled over the libraries (seeds) of an algorithm.

    Each cell has the pooled rate with its Wilson 95% interval over all trials, the per-library
    rates and purities, the paper's value, the share of judged sub-windows labelled "no skill"
    and the share of trials that terminated early. A cell is unreliable when any of its
    libraries' judge purity is below ``PURITY_FLOOR``.
    """
    cells = []
    algorithms = sorted({r["algorithm"] for r in records}, key=("lts", "diayn").index)
    for algorithm in algorithms:
        for controller in CONTROLLERS:
            mine = [r for r in records
                    if r["algorithm"] == algorithm and r["controller"] == controller]
            if not mine:
                continue
            wins = sum(r["success"] for r in mine)
            low, high = wilson_interval(wins, len(mine))
            libraries = sorted({r["library"] for r in mine})
            per_library = {}
            for library in libraries:
                own = [r for r in mine if r["library"] == library]
                per_library[library] = 100.0 * sum(r["success"] for r in own) / len(own)
            judged = [x for r in mine for x in r["labels"]]
            rates = list(per_library.values())
            cells.append({
                "algorithm": algorithm, "controller": controller, "trials": len(mine),
                "successes": wins, "success_pct": 100.0 * wins / len(mine),
                "wilson95_pct": [100.0 * low, 100.0 * high],
                "per_library_pct": per_library,
                "per_library_range_pct": [min(rates), max(rates)],
                "paper_pct": PAPER_TABLE1.get(env, {}).get(algorithm, {}).get(controller),
                "judge_purity": {lib: purity[lib] for lib in libraries},
                "unreliable": any(purity[lib] < PURITY_FLOOR for lib in libraries),
                "no_skill_pct": 100.0 * float(np.mean([x == NO_SKILL for x in judged]))
                if judged else 0.0,
                "terminated_pct": 100.0 * float(np.mean([not r["complete"] for r in mine])),
                "mean_final_target_posterior": float(np.mean(
                    [r["final_posterior"][r["target"]] for r in mine])),
            })
    return cells


def judged_cells(records: list[dict], references: dict[str, dict], n_skills: int, env: str,
                 random_state: int = 0, judge: str = "inductive") -> tuple[list[dict], dict]:
    """Judge ``records`` (in place) and summarise them: ``(cells, purity per library)``."""
    purity = judge_records(records, references, n_skills, random_state, judge)
    return summarise_cells(records, purity, env), purity


def ablation_cells(records: list[dict], references: dict[str, dict], n_skills: int, env: str,
                   judge: str = "transductive", random_state: int = 0) -> list[dict]:
    """The cells under another judge, on copies (the records keep their own labels)."""
    copies = [{k: v for k, v in r.items() if k not in ("feature_trace", "state_trace")}
              for r in records]
    cells, _ = judged_cells(copies, references, n_skills, env, random_state, judge)
    return cells


def _feature_names(spec, dims: list[int]) -> list[str]:
    """Readable names of feature dims: the env spec's where it names them, else obs[d]."""
    known = dict(zip(spec.feature_dims, spec.feature_names))
    return [known.get(d, f"obs[{d}]") for d in dims]


def _tsne_sample(states: list[np.ndarray], rng: np.random.Generator) -> list[list]:
    out = []
    for skill_states in states:
        take = rng.choice(len(skill_states), min(TSNE_POINTS_PER_SKILL, len(skill_states)),
                          replace=False)
        out.append(np.round(skill_states[np.sort(take)], 5).tolist())
    return out


def _versions(lib: SkillLibrary, name: str, version) -> list[int]:
    """``version`` resolved to a list: every version for "all", else the one it names."""
    if version == "all":
        versions = lib.versions(name)
        if not versions:
            raise InvalidInputError(f"library {lib.root} has no versions of {name!r}")
        return versions
    return [lib.resolve(name, version)]


def _master_version(lib: SkillLibrary, name: str, version, skills) -> int | None:
    """The meta entry ``name`` to drive ``skills``: the given version, or with ``version`` None
    (or several skill seeds) the latest one trained on exactly this skill version."""
    if version is not None:
        return lib.resolve(name, version)
    for candidate in sorted(lib.versions(name), reverse=True):
        trained_on = lib.manifest(name, candidate).get("skills", {})
        if (trained_on.get("name"), trained_on.get("version")) == (skills.name, skills.version):
            return candidate
    return None


def evaluate(
    library_root: str,
    skills: dict[str, tuple[str, int | str | None]],
    masters: dict[str, tuple[str, int | str | None] | None] | None = None,
    config: TrialConfig | None = None,
    executor: Executor | str = "process",
    workers: int | None = None,
    address: str | None = None,
    curve_pairs: int | None = None,
    progress: str | None = None,
    judge: str = "inductive",
) -> dict[str, Any]:
    """Every Table 1 cell for ``skills`` ({"lts": (name, version), "diayn": ...}) in one env.

    A version of "all" judges every version (seed) of that name: cells pool their trials, with
    the per-seed rates beside. Each version is judged against its own references, and its master
    is the latest entry of the master name trained on that version (or the version given, for a
    single skill version). ``judge`` is ``inductive`` (the protocol) or ``transductive``; the
    other judge's cells are kept as ``ablation_cells``. ``progress`` labels a progress bar over
    the trial chunks (None: no bar). ``executor`` runs the trial jobs (a kind with ``workers``
    and a Ray ``address``, or an :class:`~skilllib.parallel.Executor`).
    """
    if not isinstance(executor, Executor):
        executor = Executor(executor, workers, address)
    config = config or TrialConfig()
    lib = SkillLibrary(library_root, read_only=True)
    versions = {alg: _versions(lib, name, version) for alg, (name, version) in skills.items()}
    sets = {alg: [lib.load(skills[alg][0], v) for v in vs] for alg, vs in versions.items()}
    _check_sets([s for seeds in sets.values() for s in seeds])
    masters = masters or {}
    first = next(iter(sets.values()))[0]
    n, env = first.num_skills, first.env_spec.key
    chunks, master_refs = [], {}
    for alg, seeds in sets.items():
        for s in seeds:
            ref = masters.get(alg)
            meta = None
            if ref is not None:
                number = _master_version(lib, ref[0], ref[1] if len(seeds) == 1 else None, s)
                meta = None if number is None else (ref[0], number)
            master_refs[_library_label(s)] = meta
            chunks += make_chunks(library_root, (s.name, s.version), alg, meta, n, config)
    records = [r for chunk in run_jobs(trial_jobs(chunks), executor, progress) for r in chunk]
    references, div, curves, shares, tsne = {}, {}, {}, {}, {}
    rng = np.random.default_rng(config.seed)
    pairs = list(combinations(range(n), 2))[: curve_pairs or None]
    for alg, seeds in sets.items():
        for s in seeds:
            ref = reference_segments(s, config)
            references[_library_label(s)] = {"features": np.round(ref["features"], 6).tolist(),
                                             "labels": ref["labels"].tolist()}
            if s is not seeds[0]:
                continue  # figures and diversity describe the first (latest) version
            div[alg] = {**diversity(ref["feature_values"]),
                        "feature_values": [np.round(v[::10], 4).tolist()
                                           for v in ref["feature_values"]]}
            curves[alg] = [transition_curve(s, i, j, config.K, seed=config.seed + 31,
                                            feature_dims=config.dims(s)) for i, j in pairs]
            shares[alg] = transition_quality(s.act, s.discriminate, s.env_spec, n, K=config.K,
                                             seed=config.seed + 20_000)
            tsne[alg] = _tsne_sample(ref["states"], rng)
    other = "transductive" if judge == "inductive" else "inductive"
    ablation = {other: ablation_cells(records, references, n, env, other)}
    cells, purity = judged_cells(records, references, n, env, judge=judge)
    smoothness = {alg: float(np.mean([c["largest_relative_jump"][0] for c in cs]))
                  for alg, cs in curves.items()}
    return {
        "env": env,
        "config": asdict(config),
        "judge": judge,
        "executor": executor.kind,
        "libraries": {alg: {"name": seeds[0].name, "version": seeds[0].version,
                            "versions": [s.version for s in seeds],
                            "algorithm": seeds[0].manifest["algorithm"],
                            "training_steps": seeds[0].manifest["training"]["steps"],
                            "feature_dims": config.dims(seeds[0]),
                            "feature_names": _feature_names(seeds[0].env_spec,
                                                             config.dims(seeds[0])),
                            "masters": {_library_label(s): None
                                        if master_refs[_library_label(s)] is None else
                                        "{}@{}".format(*master_refs[_library_label(s)])
                                        for s in seeds}}
                      for alg, seeds in sets.items()},
        "n_skills": n,
        "cells": cells,
        "ablation_cells": ablation,
        "judge_purity": purity,
        "judge_protocol": JUDGE_PROTOCOL,
        "diversity": div,
        "transition_curves": curves,
        "transition_shares": shares,
        "smoothness": smoothness,
        "tsne_states": tsne,
        "references": references,
        "records": records,
    }
