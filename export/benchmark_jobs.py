"""The downstream benchmark's job bodies (run in a worker, serial, process or Ray) and the cache
of their results.

A job is a plain dict that :func:`export.benchmark.plan_jobs` made; each body returns the
job's result for the report (``evaluation.downstream_report``). Kinds:

- :func:`run_job`: a master over a library (``meta.downstream.train_master``) or SAC from
  scratch trained on one task from one seed, evaluated on the held-out episodes at every
  checkpoint (each episode's success kept) and a master also on its seed's validation
  episodes;
- :func:`evaluate_job`: a published master re-evaluated at the budget, no training;
- :func:`baseline_job`: a library's baselines (``meta.baselines``: random switching, the best
  primitive held alone, the scripted oracle, and for LTS the latent oracle) chosen on a seed's
  validation episodes and evaluated on the held-out ones, a method row each;
- :func:`coverage_job`: what each primitive of a library does alone on a task;
- :func:`shortcut_job`: the task's scripted shortcuts (``skilllib.downstream.shortcuts``) on
  the held-out episodes.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

from skilllib.store import SkillLibrary, parse_reference

__all__ = ["baseline_job", "coverage_job", "evaluate_job", "run_job", "save_result",
           "saved_result", "shortcut_job"]

#: the job fields every result carries into the report
KEEP = ("task", "method", "seed", "budget_steps", "pretrain_steps", "skills")


def _point(steps: int, result: dict[str, list]) -> dict[str, Any]:
    """A curve point from ``run_episodes``' result: mean success and return, each episode's
    success."""
    success = [float(x) for x in result["success"]]
    return {"steps": int(steps), "success": sum(success) / len(success),
            "return": sum(result["return"]) / len(result["return"]),
            "episode_success": success}


def run_job(job: dict[str, Any], library: str, out: str | None = None) -> dict[str, Any]:
    """Train and evaluate one (task, method, seed) over the skills in ``library``, a master's
    export written into ``out``: the job's result for the report."""
    import torch

    torch.set_num_threads(1)
    start = time.perf_counter()
    validation = None
    if job["method"] == "sac":
        from skilllib.train.downstream import train_sac

        result = train_sac(job["task"], job["train_steps"], job["checkpoints"], job["seed"],
                           job["eval_seeds"])
    else:
        from meta.downstream import train_master

        skills = SkillLibrary(library, read_only=True).load(*parse_reference(job["skills"]))
        result = train_master(skills, job["task"], job["mode"], job["train_steps"],
                              job["checkpoints"], job["seed"], job["eval_seeds"],
                              hold=job["hold"], out_dir=out, learner=job["learner"],
                              validation_seeds=job["validation_seeds"],
                              schedule_steps=job.get("schedule_steps"))
        validation = result["validation"]
    past = {"past_budget": True} if job.get("schedule_steps") else {}
    return {**{k: job[k] for k in KEEP}, "curve": result["curve"], "learner": job["learner"],
            "trained_steps": result["trained_steps"], "validation": validation,
            "wall_seconds": time.perf_counter() - start, **past}


def evaluate_job(job: dict[str, Any], library: str) -> dict[str, Any]:
    """One published master re-evaluated at the budget (the job's result, no training)."""
    from meta.downstream import DownstreamMetaEnv, load_downstream_master
    from skilllib.downstream import run_episodes

    start = time.perf_counter()
    lib = SkillLibrary(library, read_only=True)
    skills = lib.load(*parse_reference(job["skills"]))
    manifest, act = load_downstream_master(lib, job["master"], job["version"], skills)

    def episodes(seeds):
        return run_episodes(lambda: DownstreamMetaEnv(skills, job["task"], job["mode"],
                                                      job["hold"]), act, seeds)

    curve = [dict(p) for p in manifest["training"]["curve"]]
    at = next(i for i, p in enumerate(curve) if p["steps"] == job["budget_steps"])
    curve[at] = _point(job["budget_steps"], episodes(job["eval_seeds"]))
    validation = (_point(job["budget_steps"], episodes(job["validation_seeds"]))
                  if job.get("validation_seeds") else None)
    return {**{k: job[k] for k in KEEP}, "curve": curve, "learner": job.get("learner"),
            "trained_steps": manifest["training"]["steps"], "validation": validation,
            "recorded_success": manifest["metrics"]["heldout_success"],
            "wall_seconds": time.perf_counter() - start}


def baseline_job(job: dict[str, Any], library: str) -> dict[str, Any]:
    """A library's three baselines on one task for one seed: ``{"rows": [a result per
    baseline, as method LIB-NAME]}`` (no training: one point, at the budget)."""
    from meta.baselines import library_baselines

    start = time.perf_counter()
    skills = SkillLibrary(library, read_only=True).load(*parse_reference(job["skills"]))
    found = library_baselines(skills, job["task"], job["validation_seeds"], job["eval_seeds"],
                              hold=job["hold"], seed=job["seed"],
                              latent=job.get("latent_episodes") is not None,
                              latent_episodes=job.get("latent_episodes"))
    seconds = (time.perf_counter() - start) / len(found)
    rows = []
    for name, b in found.items():
        point = {"steps": job["budget_steps"], "success": b["success"], "return": b["return"],
                 "episode_success": b["episode_success"]}
        rows.append({**{k: job[k] for k in KEEP}, "method": f"{job['family']}-{name}",
                     "curve": [point], "learner": None, "trained_steps": 0,
                     "validation": None, "chosen": b["chosen"], "wall_seconds": seconds})
    return {"rows": rows}


def coverage_job(job: dict[str, Any], library: str) -> dict[str, Any]:
    """What one library version holds for one task (``meta.downstream.primitive_coverage``)."""
    from meta.downstream import primitive_coverage

    skills = SkillLibrary(library, read_only=True).load(*parse_reference(job["skills"]))
    return {"task": job["task"], "skills": job["skills"],
            **primitive_coverage(skills, job["task"], job["seeds"], job["hold"])}


def shortcut_job(job: dict[str, Any]) -> dict[str, Any]:
    """Every scripted shortcut's success on one task over the held-out episodes."""
    from skilllib.downstream.shortcuts import SHORTCUT_BAR, shortcut_success

    return {"task": job["task"], "bar": SHORTCUT_BAR,
            "success": shortcut_success(job["task"], job["seeds"])}


def save_result(path: str | Path, signature: dict[str, Any], result: dict[str, Any]) -> None:
    """A finished job's result beside its settings, written whole or not at all."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text(json.dumps({"job": signature, "result": result}))
    os.replace(tmp, path)


def saved_result(path: str | Path, signature: dict[str, Any]) -> dict[str, Any] | None:
    """The result saved by an earlier run with the same settings, else None (an unreadable
    one is recomputed, never trusted)."""
    path = Path(path)
    if not path.is_file():
        return None
    try:
        saved = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return saved["result"] if saved.get("job") == signature else None
