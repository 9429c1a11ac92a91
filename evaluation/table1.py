"""Table 1 end to end: for each env, find (or train) LTS and DIAYN skills and their masters,
run every cell, and write one report.

Entries are looked up as ``<env>/lts``, ``<env>/diayn``, ``<env>/lts-master`` and
``<env>/diayn-master`` in the library (the shipped pretrained one by default). Where an env has
none of them, they are trained into ``<out>/library`` with a stated budget (``QUICK_BUDGET``
under ``--quick``, ``FULL_BUDGET`` otherwise), and the report says so.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from evaluation.evaluate import evaluate
from evaluation.report import write_report
from evaluation.transition import TrialConfig
from skilllib.envs import ENVS
from skilllib.store import SkillLibrary

__all__ = ["FULL_BUDGET", "QUICK_BUDGET", "TABLE1_ENVS", "table1"]

TABLE1_ENVS = ("mountaincar", "pendulum", "cartpole", "halfcheetah")
QUICK_BUDGET = {"skill_steps": 4000, "meta_steps": 1024, "trials": 10, "reference_episodes": 20}
FULL_BUDGET = {"skill_steps": 100_000, "meta_steps": 20_000, "trials": 100,
               "reference_episodes": 40}
ENTRIES = {"lts": "{env}/lts", "diayn": "{env}/diayn", "lts_master": "{env}/lts-master",
           "diayn_master": "{env}/diayn-master"}


def _present(lib: SkillLibrary, env: str) -> bool:
    return all(lib.versions(pattern.format(env=env)) for pattern in ENTRIES.values())


def _train_env(lib: SkillLibrary, env: str, budget: dict[str, int], seed: int, work: Path) -> None:
    """Train and publish the four entries of one env (imports the trainers: needs torch)."""
    from export import export_trainer
    from meta import TransitionTask
    from meta.train import train_meta
    from skilllib.config import SkillConfig
    from skilllib.trainer import SkillTrainer

    for algorithm, mode in (("lts", "latent"), ("diayn", "weights")):
        config = SkillConfig(env=env, algorithm=algorithm, total_steps=budget["skill_steps"],
                             seed=seed, n_envs=8, gradient_steps=2, tensorboard=False,
                             learning_starts=min(1000, budget["skill_steps"] // 4))
        trainer = SkillTrainer(config)
        trainer.train()
        export_trainer(trainer, work / f"{env}-{algorithm}")
        name = f"{env}/{algorithm}"
        skills = lib.load(name, lib.publish(work / f"{env}-{algorithm}", name))
        train_meta(skills, TransitionTask(), mode=mode, steps=budget["meta_steps"], seed=seed,
                   out_dir=work / f"{env}-{algorithm}-master")
        lib.publish(work / f"{env}-{algorithm}-master", f"{name}-master")


def table1(out_dir: str | Path, envs=None, quick: bool = False, library_root=None,
           executor: str = "process", trials: int | None = None, workers: int | None = None,
           address: str | None = None, seed: int = 0) -> Path:
    """Run Table 1 for ``envs`` and write the report into ``out_dir``; returns report.md."""
    start = time.perf_counter()
    envs = list(envs or TABLE1_ENVS)
    for env in envs:
        if env not in ENVS:
            raise ValueError(f"unknown env {env!r}; known: {', '.join(ENVS)}")
    budget = QUICK_BUDGET if quick else FULL_BUDGET
    n_trials = trials or budget["trials"]
    if n_trials <= 0:
        raise ValueError(f"trials must be > 0, got {n_trials}")
    out = Path(out_dir)
    if library_root is None:
        from skilllib import pretrained

        source = pretrained()
    else:
        source = SkillLibrary(library_root, read_only=True)
    work = SkillLibrary(out / "library")
    config = TrialConfig(n_trials=n_trials, reference_episodes=budget["reference_episodes"],
                         seed=seed)
    notes = [f"trials per ordered pair and cell: {n_trials}" + (" (--quick)" if quick else "")]
    reports: dict[str, Any] = {}
    for env in envs:
        lib = source
        if not _present(source, env):
            _train_env(work, env, budget, seed, out / "runs")
            lib = work
            notes.append(
                f"{env}: no trained skills in {source.root}; trained here with "
                f"{budget['skill_steps']} env steps per skill set and {budget['meta_steps']} "
                f"meta decisions per master (the paper trains far longer)")
        refs = {k: (pattern.format(env=env), None) for k, pattern in ENTRIES.items()}
        reports[env] = evaluate(
            str(lib.root), {"lts": refs["lts"], "diayn": refs["diayn"]},
            {"lts": refs["lts_master"], "diayn": refs["diayn_master"]}, config,
            executor=executor, workers=workers, address=address)
        reports[env]["library_root"] = str(lib.root)
    write_report(reports, out, notes, {"wall_seconds": time.perf_counter() - start,
                                       "quick": quick})
    return out / "report.md"
