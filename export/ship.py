"""Shipping: the workflows that train, export, measure and publish library entries.

``ship`` (skills, one job per seed), ``meta ship`` (a judged master per skill version) and
``table1 --train-missing`` run these. Each job is a top-level function of plain data that writes
one folder (``out``) and returns its figures, so any :class:`skilllib.parallel.Executor` runs it,
a Ray cluster included; the caller publishes what comes back. The decisions of what a shipped
entry is (a master's recipe, its budget, what ``--train-missing`` trains) are made here, not in
the command line.
"""

from __future__ import annotations

import json
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

from skilllib.errors import InvalidInputError
from skilllib.parallel import Executor, Job, LibraryPart
from skilllib.store import SkillLibrary

__all__ = ["MASTER_MODES", "MASTER_RECIPES", "MASTER_STEPS", "SELECT_PREFERENCE",
           "VALIDATION_TRIALS", "master_job", "master_jobs", "publish_master", "ship_seed",
           "train_missing"]

MASTER_STEPS = 20_000  # decisions per shipped master (docs/results.md: the time it takes)
#: the paper's LTS-master (a path over the transition latents) and DIAYN-master (weights)
MASTER_MODES = {"lts": "path", "diayn": "weights"}
#: how a shipped master is trained (docs/design.md, "Residual masters"); ``select`` trains
#: every one and keeps the best on validation trials
MASTER_RECIPES = {"plain": {"residual": False, "keep_best": False},
                  "residual": {"residual": True, "keep_best": True},
                  "smooth": {"residual": True, "keep_best": False, "steps": 0}}
SELECT_PREFERENCE = ("residual", "smooth", "plain")  # ``select``'s order on a tie
#: per ordered pair, at most: the trials ``select`` chooses a recipe on (as many as the held-out
#: trials where those are fewer, so a quick run stays quick)
VALIDATION_TRIALS = 10


def ship_seed(config_json: str, name: str, recipe: dict | None, out: str) -> dict[str, Any]:
    """Train one seed of a recipe into ``out/run``, export it to ``out/export`` and measure
    every figure of :func:`evaluation.library_quality.library_figures` into its export.json (with
    ``recipe``, the run's recipe record); returns the figures. Publishing is the caller's."""
    from evaluation.library_quality import library_figures
    from export.skills import export_trainer
    from skilllib.train.config import SkillConfig
    from skilllib.train.parallel import one_torch_thread
    from skilllib.train.trainer import SkillTrainer

    config = SkillConfig.from_dict(json.loads(config_json))
    with one_torch_thread():
        trainer = SkillTrainer(config, run_dir=Path(out) / "run")
        metrics = trainer.train()
        exported = Path(out) / "export"
        export_trainer(trainer, exported)
    with tempfile.TemporaryDirectory() as scratch:
        staged = SkillLibrary(scratch)
        figures = library_figures(staged.load(name, staged.publish(exported, name)))
    fields = json.loads((exported / "export.json").read_text())
    fields["metrics"].update(figures)
    fields["metrics"]["env_steps"] = trainer.num_timesteps
    fields["metrics"]["wall_seconds"] = metrics["time/train_seconds"]
    if recipe is not None:
        fields["recipe"] = recipe
    (exported / "export.json").write_text(json.dumps(fields, indent=2, sort_keys=True))
    return {"seed": config.seed, "metrics": fields["metrics"]}


def master_job(skills: list, algorithm: str, steps: int, seed: int, trials: int,
               recipe: str, library_root: str, out: str) -> dict[str, Any]:
    """Train one master of ``skills`` ([name, version] in ``library_root``) into ``out`` and
    judge it: the job of ``meta ship``.

    ``recipe`` is one of :data:`MASTER_RECIPES` (``smooth``: the smooth controller exported as
    a master, no training), or ``select``: every recipe's master, each judged on validation
    trials (``VALIDATION_SEED``, disjoint from the held-out and Table 1 trials); the best one
    (on a tie, in :data:`SELECT_PREFERENCE`'s order) is the master, judged on the held-out
    trials. So a ``select`` master is never below the smooth controller on validation. The
    figures and the recipe go into ``out/export.json``; publishing is the caller's.
    """
    import torch

    from evaluation.master_quality import VALIDATION_SEED, master_figures
    from evaluation.transition import TrialConfig, reference_segments
    from meta import TransitionTask
    from meta.train import MetaConfig, build_pool, train_meta

    torch.set_num_threads(1)
    if recipe != "select" and recipe not in MASTER_RECIPES:
        raise InvalidInputError(f"unknown master recipe {recipe!r}; known: select, "
                                f"{', '.join(MASTER_RECIPES)}")
    lib = SkillLibrary(library_root, read_only=True)
    loaded = lib.load(skills[0], skills[1])
    ref = (loaded.name, loaded.version)
    began = time.perf_counter()
    names = list(MASTER_RECIPES) if recipe == "select" else [recipe]
    validation_trials = min(VALIDATION_TRIALS, trials)
    folders = {name: Path(out) / "candidates" / name if recipe == "select" else Path(out)
               for name in names}
    # the candidates of one seed share their warm-start pool: built once
    pool = build_pool(loaded, TransitionTask(), MetaConfig(mode=MASTER_MODES[algorithm],
                                                           seed=seed))
    for name in names:
        settings = {"steps": steps, "eval_every": max(512, steps // 10), **MASTER_RECIPES[name]}
        if not settings["steps"]:
            settings["eval_every"] = 0
        train_meta(loaded, TransitionTask(), mode=MASTER_MODES[algorithm], seed=seed,
                   out_dir=folders[name], eval_episodes=16, pool=pool, **settings)
    selection = None
    if recipe == "select":
        # the candidates are judged on the same trials, against the same references
        config = TrialConfig(n_trials=validation_trials, seed=VALIDATION_SEED)
        references = reference_segments(loaded, config)
        validation = {name: master_figures(library_root, ref, algorithm, folders[name],
                                           n_trials=validation_trials, config=config,
                                           seed=VALIDATION_SEED, controllers=("master",),
                                           references=references)["success_pct"]
                      for name in names}
        chosen = max(SELECT_PREFERENCE, key=lambda name: validation[name])  # first on a tie
        selection = {"by": "validation success_pct", "trial_seed": VALIDATION_SEED,
                     "trials_per_pair": validation_trials, "candidates": validation,
                     "chosen": chosen}
        for item in folders[chosen].iterdir():  # the chosen master is the run folder's export
            target = Path(out) / item.name
            (shutil.copytree if item.is_dir() else shutil.copy2)(item, target)
    seconds = time.perf_counter() - began
    figures = master_figures(library_root, ref, algorithm, out, n_trials=trials)
    if recipe == "select":
        shutil.rmtree(Path(out) / "candidates")
    chosen = selection["chosen"] if selection else recipe
    # the learning curve is in the export's training.curve already
    fields = json.loads((Path(out) / "export.json").read_text())
    fields["metrics"] = {**figures, "train_seconds": round(seconds, 1)}
    fields["recipe"] = {"name": chosen, "asked": recipe, "selection": selection}
    (Path(out) / "export.json").write_text(json.dumps(fields, indent=2, sort_keys=True))
    return {"version": loaded.version, "train_seconds": seconds, "figures": figures,
            "recipe": chosen, "selection": selection}


def master_jobs(lib: SkillLibrary, name: str, versions: list[int], algorithm: str, steps: int,
                seed: int, trials: int, recipe: str, outs: dict[int, Path]) -> list[Job]:
    """One :func:`master_job` per version of ``name``, each reading only its version."""
    return [Job(master_job, {"skills": [name, v], "algorithm": algorithm, "steps": steps,
                             "seed": seed, "trials": trials, "recipe": recipe},
                reads={"library_root": LibraryPart(lib.root, [(name, v)])}, writes=outs[v])
            for v in versions]


def publish_master(lib: SkillLibrary, name: str, out: Path, done: dict[str, Any]) -> dict:
    """Publish a finished :func:`master_job` as the next version of ``NAME-master``; the
    summary line ``meta ship`` prints."""
    target = f"{name}-master"
    published = lib.publish(out, target)
    figures = done["figures"]
    return {"name": target, "version": published, "skills": f"{name}@{done['version']}",
            "train_seconds": round(done["train_seconds"], 1),
            "success_pct": figures["success_pct"], "recipe": done["recipe"],
            "smooth_success_pct": figures["smooth_success_pct"],
            "mean_final_target_posterior": round(figures["mean_final_target_posterior"], 4)}


def train_missing(lib: SkillLibrary, env: str, budget: dict[str, int], seed: int, work: Path,
                  skills: bool = True, executor: Executor | None = None,
                  recipe: str = "select") -> None:
    """Train and publish into ``lib`` the Table 1 entries of one env that ``table1
    --train-missing`` lacks: LTS and DIAYN skills from the env's recipe (where ``skills``; at
    ``budget["skill_steps"]`` when the budget says so, else the recipe's own), then a master per
    version of each, trained as ``meta ship`` trains them (``recipe``, ``budget["meta_steps"]``
    decisions, judged on held-out trials), ``executor`` running the jobs."""
    from skilllib.train.recipes import config_from_recipe

    executor = executor or Executor("serial")
    for algorithm in MASTER_MODES:
        name = f"{env}/{algorithm}"
        if skills:
            given = {"total_steps": budget["skill_steps"],
                     "learning_starts": min(1000, budget["skill_steps"] // 4)
                     } if budget.get("skill_steps") else {}
            config = config_from_recipe(env, algorithm, seed=seed, tensorboard=False, **given)
            out = work / f"{env}-{algorithm}"
            executor.run([Job(ship_seed, {"config_json": config.to_json(), "name": name,
                                          "recipe": None}, writes=out)])
            lib.publish(out / "export", name)
        versions = lib.versions(name)
        outs = {v: work / f"{env}-{algorithm}-v{v}-master" for v in versions}
        jobs = master_jobs(lib, name, versions, algorithm, budget["meta_steps"], seed,
                           budget.get("master_trials", 10), recipe, outs)
        for job, done in zip(jobs, executor.run(jobs)):
            publish_master(lib, name, Path(job.writes), done)
