"""Table 1 end to end: for each env, find (or train) LTS and DIAYN skills and their masters,
run every cell, and write one report.

Entries are looked up as ``<env>/lts``, ``<env>/diayn``, ``<env>/lts-master`` and
``<env>/diayn-master`` in the library (the shipped pretrained one by default); ``env`` is any
library prefix (a preset's key, or a user's ``pointmass``), each library carrying the env spec
it is judged on. Where an env's masters are missing, the caller's ``train_missing(library, env,
budget, seed, work, skills=...)`` trains them into ``<out>/library``: over copies of the skills
found (``skills=False``), or skills and masters both for a preset with no skills at all, with a
stated budget (``QUICK_BUDGET`` under ``--quick``, ``FULL_BUDGET`` otherwise), and the report
says so. Training lives in :func:`export.ship.train_missing`, never here: evaluation imports
only the runtime and meta.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from evaluation.evaluate import evaluate
from evaluation.report import write_report
from evaluation.transition import TrialConfig
from skilllib.envs import ENVS
from skilllib.errors import InvalidInputError, VersionNotFoundError
from skilllib.parallel import Executor
from skilllib.store import SkillLibrary, validate_name

__all__ = ["FULL_BUDGET", "QUICK_BUDGET", "TABLE1_ENVS", "table1"]

TABLE1_ENVS = ("mountaincar", "pendulum", "cartpole", "halfcheetah")
#: what ``--train-missing`` trains: skills at ``skill_steps`` env steps (None: the recipe's own
#: budget), masters of ``meta_steps`` decisions as ``meta ship`` trains them, each judged on
#: ``master_trials`` held-out trials per pair before it is published
QUICK_BUDGET = {"skill_steps": 4000, "meta_steps": 1024, "master_trials": 4, "trials": 10,
                "reference_episodes": 20}
FULL_BUDGET = {"skill_steps": None, "meta_steps": 20_000, "master_trials": 20, "trials": 100,
               "reference_episodes": 40}
ENTRIES = {"lts": "{env}/lts", "diayn": "{env}/diayn", "lts_master": "{env}/lts-master",
           "diayn_master": "{env}/diayn-master"}


def _present(lib: SkillLibrary, env: str, entries=tuple(ENTRIES)) -> bool:
    return all(lib.versions(ENTRIES[k].format(env=env)) for k in entries)


def table1(out_dir: str | Path, envs=None, quick: bool = False, library_root=None,
           executor: Executor | str = "process", trials: int | None = None,
           workers: int | None = None, address: str | None = None, seed: int = 0,
           train_missing: Callable[..., None] | None = None, quiet: bool = False,
           judge: str = "inductive", versions: str = "latest",
           decisions: int | None = None) -> Path:
    """Run Table 1 for ``envs`` and write the report into ``out_dir``; returns report.md.

    Unless ``quiet``, a progress bar per env runs on stderr over its trial chunks. ``versions``
    "all" judges every version (seed) of each entry, pooled per cell; ``judge`` picks the judge;
    ``decisions`` replaces the budget's meta decisions per master that ``train_missing`` trains.
    """
    start = time.perf_counter()
    if not isinstance(executor, Executor):
        executor = Executor(executor, workers, address)
    envs = list(envs or TABLE1_ENVS)
    for env in envs:
        if not isinstance(env, str) or "/" in env:
            raise InvalidInputError(f"env {env!r}: a library prefix such as pendulum or pointmass")
        validate_name(f"{env}/lts")
    budget = dict(QUICK_BUDGET if quick else FULL_BUDGET)
    if decisions is not None:
        if int(decisions) != decisions or decisions <= 0:
            raise InvalidInputError(f"decisions must be an integer > 0, got {decisions!r}")
        budget["meta_steps"] = int(decisions)
    n_trials = budget["trials"] if trials is None else trials
    if n_trials <= 0:
        raise InvalidInputError(f"trials must be > 0, got {n_trials}")
    # a master --train-missing trains is judged on no more trials per pair than the table
    budget["master_trials"] = min(budget["master_trials"], n_trials)
    out = Path(out_dir)
    if library_root is None:
        from skilllib import pretrained

        source = pretrained()
    else:
        source = SkillLibrary(library_root, read_only=True)
        if train_missing is None or Path(library_root).exists():
            source.require_root()
    work = SkillLibrary(out / "library")
    config = TrialConfig(n_trials=n_trials, reference_episodes=budget["reference_episodes"],
                         seed=seed)
    notes = [f"trials per ordered pair and cell: {n_trials}" + (" (--quick)" if quick else "")]
    reports: dict[str, Any] = {}
    for env in envs:
        lib = source
        if not _present(source, env):
            has_skills = _present(source, env, ("lts", "diayn"))
            missing = [ENTRIES[k].format(env=env) for k in ENTRIES
                       if not source.versions(ENTRIES[k].format(env=env))]
            if train_missing is None:
                raise VersionNotFoundError(
                    f"{env}: the library {str(source.root)!r} has no entries "
                    f"{', '.join(missing)} (train them with --train-missing)")
            if not has_skills and env not in ENVS:
                raise VersionNotFoundError(
                    f"{env}: the library {str(source.root)!r} has no skills {env}/lts and "
                    f"{env}/diayn, and {env!r} is no preset whose recipe could train them: "
                    f"train them with skilllib train --env GYM_ID and publish them with "
                    f"skilllib export")
            if has_skills:  # the masters only, beside copies of the skills they drive
                for k in ("lts", "diayn"):
                    name = ENTRIES[k].format(env=env)
                    numbers = (source.versions(name) if versions == "all"
                               else [source.resolve(name)])
                    for number in numbers:
                        work.copy_from(source, f"{name}@{number}")
            train_missing(work, env, budget, seed, out / "runs", skills=not has_skills,
                          executor=executor)
            lib = work
            if has_skills:
                notes.append(
                    f"{env}: no masters in {source.root}; trained here over its skills with "
                    f"{budget['meta_steps']} meta decisions per master (the paper trains far "
                    f"longer)")
            else:
                steps = budget["skill_steps"] or "the recipe's"
                notes.append(
                    f"{env}: no trained skills in {source.root}; trained here with "
                    f"{steps} env steps per skill set and "
                    f"{budget['meta_steps']} meta decisions per master (the paper trains far "
                    f"longer)")
        version = "all" if versions == "all" else None
        refs = {k: (pattern.format(env=env), version if k in ("lts", "diayn") else None)
                for k, pattern in ENTRIES.items()}
        reports[env] = evaluate(
            str(lib.root), {"lts": refs["lts"], "diayn": refs["diayn"]},
            {"lts": refs["lts_master"], "diayn": refs["diayn_master"]}, config,
            executor=executor, progress=None if quiet else f"table1 {env}", judge=judge)
        reports[env]["library_root"] = str(lib.root)
    write_report(reports, out, notes, {"wall_seconds": time.perf_counter() - start,
                                       "quick": quick})
    return out / "report.md"
