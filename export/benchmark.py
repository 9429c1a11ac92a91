"""The downstream benchmark as a Python API: does a skill library make a new task cheaper?

``Benchmark`` says what runs (tasks, methods, seeds, budgets, the library), :func:`plan_jobs`
turns it into (task, method, seed) jobs, checked before any runs, and :func:`run_benchmark`
runs them on any :class:`~skilllib.parallel.Executor` and writes the report
(:mod:`evaluation.downstream_report`). Every job trains on the task for its budget of base env
steps and evaluates its deterministic policy on held-out episodes at fixed checkpoints; a
master's job reads only the skill version it drives and writes its export into one folder, so
a Ray cluster without a shared filesystem runs it. ``skilllib downstream`` parses its command
line into a ``Benchmark`` and calls this module.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from evaluation.downstream_report import STILL_RISING
from export.benchmark_jobs import (
    baseline_job,
    coverage_job,
    evaluate_job,
    run_job,
    save_result,
    saved_result,
    shortcut_job,
)
from skilllib.downstream import (
    EDITION,
    library_env,
    master_name,
    resolve_task,
    short_name,
    success_twin,
    task_ids,
    task_name,
    task_rules,
)
from skilllib.errors import InvalidInputError, VersionNotFoundError
from skilllib.parallel import Executor, Job, LibraryPart
from skilllib.store import SkillLibrary, parse_reference

__all__ = ["BASELINES", "BUDGETS", "CHECKPOINTS", "DEFAULT_BUDGET", "FAMILIES", "HELDOUT_SEED",
           "LEARNER", "METHODS", "QUICK_CHECKPOINTS", "QUICK_EPISODES", "QUICK_SCALE",
           "Benchmark", "methods_for", "plan_coverage", "plan_jobs",
           "plan_past_budget", "plan_shortcuts", "run_benchmark", "sac_budgets",
           "validation_seeds"]

#: base env steps per method, by task (dense and sparse alike)
BUDGETS = {"HalfCheetahVelocitySchedule": 200_000, "CartPolePositionSchedule": 200_000,
           "PendulumModeSchedule": 100_000, "MountainCarWaypoints": 100_000}
DEFAULT_BUDGET = 100_000  # base env steps for a task outside BUDGETS
#: shares of the budget at which every job is evaluated
CHECKPOINTS = (0.05, 0.125, 0.25, 0.5, 1.0)
#: the tasks on which SAC from scratch goes on past the budget, to the cost of a library's
#: master counted whole (its pretraining + the budget; ``sac_extend`` budgets where given), its
#: checkpoints giving both figures: does learning from scratch catch up at the same total? The
#: tasks where a library's best master beats SAC at the budget in the full run, the 95 %
#: intervals apart (docs/downstream/report.md): CartPole's two (lts-spread-select 0.78 / 0.60
#: against SAC's 0.33 / 0.03), dense HalfCheetah (lts-grid 0.69, lts-select 0.55 against SAC's
#: 0.06) and sparse HalfCheetah (rounds 23-26); on MountainCar the DIAYN select master's 0.20
#: against SAC's 0.13 / 0.12 is a tie
EXTENDED = ("skilllib/HalfCheetahVelocityScheduleSparse-v0",
            "skilllib/HalfCheetahVelocitySchedule-v1",
            "skilllib/HalfCheetahVelocityScheduleSparse-v1",
            "skilllib/CartPolePositionSchedule-v1", "skilllib/CartPolePositionScheduleSparse-v1")
#: the master modes a library family of each algorithm is driven in
FAMILY_MODES = {"lts": ("select", "weights", "latent", "grid", "latent-flat"),
                "diayn": ("select", "weights")}
#: a library's baselines (``meta.baselines``), methods of no learning: FAMILY-random,
#: FAMILY-best-primitive, FAMILY-oracle, and for an LTS family FAMILY-latent-oracle
BASELINES = ("random", "best-primitive", "oracle")
LATENT_BASELINES = ("latent-oracle",)
LATENT_EPISODES = 5  # the latent oracle's choosing episodes, each holding all 58 latents
#: the library families every benchmark drives by default: ``ENV/lts`` and ``ENV/diayn``
FAMILIES = ("lts", "diayn")


def methods_for(families=FAMILIES) -> dict[str, tuple[str | None, str | None]]:
    """Method -> (library family, master mode; None for a baseline), ``sac`` -> (None, None).
    A family is a library name's part after ``ENV/``: ``lts``, ``diayn``, or a variant of one
    (``lts-spread``: the library ``cartpole/lts-spread``), driven in its algorithm's modes
    (:data:`FAMILY_MODES`, by the part before the first ``-``)."""
    out: dict[str, tuple[str | None, str | None]] = {"sac": (None, None)}
    for family in families:
        base = family.split("-")[0]
        if base not in FAMILY_MODES:
            raise InvalidInputError(f"family {family!r}: expected lts, diayn or a variant of "
                                    f"one (lts-NAME, diayn-NAME)")
        out.update({f"{family}-{mode}": (family, mode) for mode in FAMILY_MODES[base]})
        kinds = BASELINES + (LATENT_BASELINES if base == "lts" else ())
        out.update({f"{family}-{name}": (family, None) for name in kinds})
    return out


METHODS = methods_for()
#: the learner of each master mode (``meta.learners``): DQN for the Discrete choices (on the
#: dense HalfCheetah task 0.58 on validation episodes against PPO's 0.16, a tie on the sparse
#: one), PPO for the rest (SAC tied with it on the sparse task at three times the cost);
#: the search: docs/history/round-26.md
LEARNER = {"select": "dqn", "grid": "dqn", "weights": "ppo", "latent": "ppo",
           "latent-flat": "ppo"}
HELDOUT_SEED = 1_000_000  # held-out episodes reset from HELDOUT_SEED + e
#: ``--quick``: a smoke run of every part on 2 cores in under 15 minutes (docs/history/round-28.md):
#: a sixteenth of every budget, 10 held-out episodes, two checkpoints (half-way and the end)
QUICK_SCALE, QUICK_EPISODES, QUICK_CHECKPOINTS = 0.0625, 10, (0.5, 1.0)
#: a training seed's own validation episodes reset from VALIDATION_SEED + 1000 · seed + e (its
#: training envs from 1000 · seed + i): the episodes a best master is chosen on
VALIDATION_SEED = 2_000_000


def validation_seeds(seed: int, episodes: int) -> list[int]:
    """The validation episodes of training seed ``seed`` (never the held-out ones)."""
    return [VALIDATION_SEED + 1000 * int(seed) + e for e in range(int(episodes))]


#: the settings a finished job's saved result must share with a planned job to stand for it
#: what a saved job result must match to be reused: a change of any of these (the learner's
#: settings included) trains the job again
_SIGNATURE = ("task", "method", "seed", "budget_steps", "train_steps", "checkpoints", "hold",
              "mode", "skills", "eval_seeds", "validation_seeds", "learner", "latent_episodes",
              "settings")


@dataclass
class Benchmark:
    """What one benchmark run covers (the fields of ``skilllib downstream``'s options).

    ``tasks`` and ``methods`` are lists or "all"; a task is a built-in id or bare name, or any
    gymnasium id of a :class:`~skilllib.downstream.SwitchingTask`. ``budget`` replaces every
    task's base env steps per job (default: :data:`BUDGETS`, :data:`DEFAULT_BUDGET` for another
    task); ``quick`` is a smoke run of every part: the first seed, :data:`QUICK_SCALE` of every
    budget, :data:`QUICK_EPISODES` held-out episodes (5 for validation and coverage) at
    :data:`QUICK_CHECKPOINTS`, SAC not extended, the latent oracle choosing on one episode.
    ``extend_tasks``: the tasks (ids or names, a user's too) on which SAC from scratch and the
    masters still rising train on past the budget (None: :data:`EXTENDED`). ``library`` is the
    root of the skill libraries (None: the shipped one); ``versions`` "latest" drives every
    seed's master over the latest version, "per-seed" over the version trained with its seed;
    ``families`` names the libraries driven (``ENV/FAMILY``: :func:`methods_for`; a variant
    family runs on the tasks whose env has it, ``lts`` and ``diayn`` on every task).
    """

    out: Path = Path("reports/downstream")
    tasks: list[str] | str = "all"
    methods: list[str] | str = "all"
    seeds: list[int] = field(default_factory=lambda: [0, 1, 2, 3, 4])
    budget: int | None = None
    library: Path | None = None
    versions: str = "latest"
    hold: int = 10
    episodes: int = 20
    sac_extend: int | None = None
    extend_tasks: list[str] | None = None
    quick: bool = False
    budget_scale: float = 1.0
    fresh: bool = False
    families: list[str] = field(default_factory=lambda: list(FAMILIES))

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        if self.versions not in ("latest", "per-seed"):
            raise InvalidInputError(f"versions {self.versions!r}: latest or per-seed")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise InvalidInputError(f"seeds {self.seeds!r}: expected distinct integers")
        if self.budget is not None and self.budget < 1000:
            raise InvalidInputError(f"budget must be >= 1000 base env steps, got {self.budget}")
        if not self.budget_scale > 0:
            raise InvalidInputError(f"budget_scale must be > 0, got {self.budget_scale}")
        methods_for(self.families)  # each family checked
        for name in ("hold", "episodes", "sac_extend"):
            if getattr(self, name) is not None and int(getattr(self, name)) < 1:
                raise InvalidInputError(f"{name} must be >= 1, got {getattr(self, name)}")

    def extended(self) -> set[str]:
        """The task ids on which SAC from scratch (and a master still rising) trains on past
        the budget: ``extend_tasks`` resolved, :data:`EXTENDED` by default."""
        if self.extend_tasks is None:
            return set(EXTENDED)
        return {resolve_task(t.strip()) for t in self.extend_tasks if t.strip()}

    def heldout_seeds(self) -> list[int]:
        """The held-out episodes' reset seeds, the same for every job."""
        return [HELDOUT_SEED + e for e in range(QUICK_EPISODES if self.quick else self.episodes)]

    def library_store(self) -> SkillLibrary:
        """The skill library, read only (the shipped one by default)."""
        if self.library is None:
            from skilllib import pretrained

            return pretrained()
        lib = SkillLibrary(self.library, read_only=True)
        lib.require_root()
        return lib


def _pick(given: list[str] | str, known: list[str], what: str) -> list[str]:
    if given == "all":
        return list(known)
    picked = [t.strip() for t in given if t.strip()]
    bad = [t for t in picked if t not in known]
    if bad or not picked:
        raise InvalidInputError(f"{what} {given!r}: unknown {', '.join(map(repr, bad)) or 'none'}"
                                f"; known: {', '.join(known)}")
    return picked


def _version_for(lib: SkillLibrary, name: str, seed: int, versions: str) -> int:
    if versions == "latest":
        return lib.resolve(name)
    for v in lib.versions(name):
        if lib.manifest(name, v)["training"]["seed"] == seed:
            return v
    raise VersionNotFoundError(f"versions per-seed: {name} has no version trained with seed "
                               f"{seed}")


def plan_jobs(bench: Benchmark) -> list[dict[str, Any]]:
    """Every (task, method, seed) job, checked before any runs, the longest first."""
    from meta.learners import settings_of
    from skilllib.train.downstream import SAC_SETTINGS

    tasks = (task_ids(EDITION) if bench.tasks == "all"
             else [resolve_task(t.strip()) for t in bench.tasks if t.strip()])
    known = methods_for(bench.families)
    methods = _pick(bench.methods, list(known), "methods")
    seeds = list(bench.seeds[:1] if bench.quick else bench.seeds)
    scale = (QUICK_SCALE if bench.quick else 1.0) * bench.budget_scale
    lib = bench.library_store()
    names = set(lib.names())
    extended = bench.extended()
    jobs = []
    for task_id in tasks:
        first = len(jobs)
        given = bench.budget or BUDGETS.get(task_name(task_id), DEFAULT_BUDGET)
        budget = max(1000, int(given * scale))
        env = library_env(task_id)
        baselines = {}  # library -> the baseline methods picked, run as one job per seed
        for method in methods:
            algorithm, mode = known[method]
            if algorithm not in (None, *FAMILIES) and f"{env}/{algorithm}" not in names:
                continue  # a variant family held for some envs only (cartpole/lts-spread)
            if algorithm is not None and f"{env}/{algorithm}" not in names:
                held = sorted(n.split("/", 1)[1] for n in names
                              if n.startswith(f"{env}/") and not n.endswith("-master"))
                raise InvalidInputError(
                    f"task {task_id} drives the library {env}/{algorithm} ({method}), which "
                    f"{lib.root} does not hold: train and publish it, or name the families to "
                    f"drive (--families; held for {env}: {', '.join(held) or 'none'})")
            if algorithm is not None and mode is None:
                baselines.setdefault(algorithm, []).append(method)
                continue
            extend = (sac_budgets(bench, lib, env, budget) if method == "sac"
                      and task_id in extended and not bench.quick else 1)
            shares = QUICK_CHECKPOINTS if bench.quick else CHECKPOINTS
            checkpoints = sorted({int(budget * f) for f in shares}
                                 | {budget * k for k in range(2, extend + 1)})
            for seed in seeds:
                job = _job(bench, lib, task_id, method, seed, budget, checkpoints,
                           budget * extend)
                if algorithm is not None:
                    name = f"{env}/{algorithm}"
                    job["master"] = master_name(task_id, method, env)
                    job["learner"] = LEARNER[mode]
                    job["settings"] = settings_of(job["learner"])
                    _drive(job, lib, name, seed, bench.versions)
                    job["export_dir"] = str(bench.out / "masters" / Path(job["result_path"]).stem)
                elif method == "sac":
                    job["settings"] = dict(SAC_SETTINGS)
                jobs.append(job)
        for algorithm, picked in baselines.items():
            for seed in seeds:
                job = _job(bench, lib, task_id, f"{algorithm}-baselines", seed, budget, [budget],
                           0)
                job["family"], job["picked"] = algorithm, picked
                # the latent oracle holds every latent of the grid for whole episodes: its
                # choosing episodes are few (a smoke run: one)
                job["latent_episodes"] = (None if f"{algorithm}-latent-oracle" not in picked
                                          else 1 if bench.quick else LATENT_EPISODES)
                _drive(job, lib, f"{env}/{algorithm}", seed, bench.versions)
                jobs.append(job)
        _keyed_by_rules(jobs[first:], task_id)
    # the longest first, so that the workers finish together (a baseline trains nothing, but
    # the latent oracle holds every latent of the grid: about a master's time)
    return sorted(jobs, key=lambda j: -(j["train_steps"] * (4 if j["method"] == "sac" else 1)
                                        or j["budget_steps"] * (1 if j.get("latent_episodes")
                                                                else 0.25)))


def sac_budgets(bench: Benchmark, lib: SkillLibrary, env: str, budget: int) -> int:
    """How many budgets SAC from scratch trains on an extended task (``bench.extended()``,
    :data:`EXTENDED` by default): ``sac_extend`` where given, else enough for the pretraining
    of the most pretrained library the benchmark drives on ``env`` plus the budget (a master's
    cost counted whole), in whole budgets."""
    if bench.sac_extend is not None:
        return int(bench.sac_extend)
    names = set(lib.names())
    pretrain = max((int(lib.manifest(name, v)["training"]["steps"])
                    for name in (f"{env}/{f}" for f in bench.families) if name in names
                    for v in lib.versions(name)), default=0)
    return max(1, math.ceil((pretrain + budget) / budget))


def _job(bench: Benchmark, lib: SkillLibrary, task_id: str, method: str, seed: int, budget: int,
         checkpoints: list[int], train_steps: int) -> dict[str, Any]:
    episodes = 5 if bench.quick else bench.episodes
    stem = f"{short_name(task_id)}-{method}-seed{seed}"
    return {"task": task_id, "method": method, "seed": seed, "budget_steps": budget,
            "train_steps": train_steps, "checkpoints": checkpoints, "hold": bench.hold,
            "mode": methods_for(bench.families).get(method, (None, None))[1],
            "library": str(lib.root),
            "eval_seeds": bench.heldout_seeds(),
            "validation_seeds": validation_seeds(seed, episodes), "learner": None,
            "skills": None, "pretrain_steps": None, "export_dir": None, "master": None,
            "result_path": str(bench.out / "jobs" / f"{stem}.json")}


def _keyed_by_rules(jobs: list[dict[str, Any]], task_id: str) -> None:
    """A user task's jobs carry its rules (:func:`~skilllib.downstream.task_rules`), so that
    their saved results are reused only while the rules stay as they were trained under."""
    rules = task_rules(task_id)
    if rules is not None:
        for job in jobs:
            job["rules"] = rules


def _drive(job: dict[str, Any], lib: SkillLibrary, name: str, seed: int, versions: str) -> None:
    """The job drives library ``name``: the version for its seed, and its pretraining."""
    version = _version_for(lib, name, seed, versions)
    job["skills"] = f"{name}@{version}"
    job["pretrain_steps"] = int(lib.manifest(name, version)["training"]["steps"])


def plan_shortcuts(bench: Benchmark, tasks: list[str]) -> list[dict[str, Any]]:
    """One shortcut job per task family (a built-in sparse task has its dense twin's rules):
    the generic shortcuts of any task and those its class writes down
    (:func:`~skilllib.downstream.shortcuts.scripted_shortcuts`)."""
    planned = [{"task": task, "seeds": bench.heldout_seeds(),
                "result_path": str(bench.out / "jobs" / f"shortcuts-{short_name(task)}.json")}
               for task in sorted({success_twin(t) for t in tasks})]
    for job in planned:
        _keyed_by_rules([job], job["task"])
    return planned


def plan_coverage(bench: Benchmark, results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One coverage job per (task family, library version) the results' masters drove (a
    sparse task has its dense twin's rules, so one measurement serves both)."""
    wanted = sorted({(success_twin(r["task"]), r["skills"])
                     for r in results if r.get("skills")})
    episodes = 5 if bench.quick else bench.episodes
    library = str(bench.library_store().root)
    planned = [{"task": task, "skills": skills, "hold": bench.hold, "library": library,
                "seeds": [HELDOUT_SEED + e for e in range(episodes)],
                "result_path": str(bench.out / "jobs" / f"coverage-{short_name(task)}-"
                                   f"{skills.replace('/', '-').replace('@', '-v')}.json")}
               for task, skills in wanted]
    for task in {job["task"] for job in planned}:
        _keyed_by_rules([job for job in planned if job["task"] == task], task)
    return planned


def plan_past_budget(bench: Benchmark, jobs: list[dict[str, Any]],
                     results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The masters that train on past the budget: on an extended task (``bench.extended()``,
    :data:`EXTENDED` by default), every seed of a master method whose mean success over its
    seeds rose by ``evaluation.downstream_report.STILL_RISING`` or more from half the budget to
    the budget in ``results`` (the jobs' results, in ``jobs``' order) trains again, to as many
    budgets as SAC from scratch there (:func:`sac_budgets`), evaluated at every whole budget.
    It trains the budget's run first, then on (``meta.downstream.train_master``'s
    ``schedule_steps``): its training through the budget is the budget run's; nothing of it is
    exported or validated (the report's figures at the budget and its choice of master stay the
    budget run's). None in a smoke run, nor with ``sac_extend`` 1."""
    if bench.quick:
        return []
    lib = bench.library_store()
    extended = bench.extended()
    rises: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for job, result in zip(jobs, results):
        if job["master"] is None or job["task"] not in extended:
            continue
        at = {p["steps"]: p["success"] for p in result["curve"]}
        budget = job["budget_steps"]
        if budget in at and budget // 2 in at:
            rises.setdefault((job["task"], job["method"]), []).append((at[budget // 2],
                                                                        at[budget]))
    rising = {key for key, pairs in rises.items()
              if sum(b - a for a, b in pairs) / len(pairs) >= STILL_RISING - 1e-9}
    planned = []
    for job in jobs:
        if (job["task"], job["method"]) not in rising:
            continue
        budget = job["budget_steps"]
        extend = sac_budgets(bench, lib, library_env(job["task"]), budget)
        if extend < 2:
            continue
        stem = Path(job["result_path"]).stem
        planned.append({**job, "train_steps": budget * extend, "schedule_steps": budget,
                        "checkpoints": [budget * k for k in range(1, extend + 1)],
                        "validation_seeds": [], "export_dir": None,
                        "result_path": str(Path(job["result_path"]).with_name(
                            f"{stem}-past.json"))})
    return planned


def _signature(job: dict[str, Any]) -> dict[str, Any]:
    # a past-budget job (plan_past_budget) is told apart by its schedule's budget, a user
    # task's job by its rules; the others' signatures are as they were saved before either
    # existed (a built-in task's id fixes its rules)
    extra = {k: job[k] for k in ("schedule_steps", "rules") if k in job}
    return {**{k: job.get(k) for k in _SIGNATURE}, **extra}


def _coverage_signature(job: dict[str, Any]) -> dict[str, Any]:
    return {k: job[k] for k in ("task", "skills", "seeds", "hold", "rules") if k in job}


def _shortcut_signature(job: dict[str, Any]) -> dict[str, Any]:
    return {k: job[k] for k in ("task", "seeds", "rules") if k in job}


def _reads(job: dict[str, Any]) -> dict[str, LibraryPart]:
    refs = [parse_reference(job["skills"])] if job.get("skills") else []
    if job.get("version") is not None:  # a published master, re-evaluated
        refs.append((job["master"], job["version"]))
    return {"library": LibraryPart(job["library"], refs)}


def _published_version(lib: SkillLibrary, job: dict) -> int:
    """The published master of one job: its name's version trained with the job's seed on the
    job's skills."""
    name = job["master"]
    skills_name, skills_version = job["skills"].split("@")
    for version in lib.versions(name):
        m = lib.manifest(name, version)
        if m["training"]["seed"] == job["seed"] and (m["skills"]["name"], m["skills"][
                "version"]) == (skills_name, int(skills_version)):
            return version
    raise VersionNotFoundError(f"evaluate-only: {name} has no version trained with seed "
                               f"{job['seed']} on {job['skills']} in {lib.root} (publish one "
                               f"first)")


def run_benchmark(bench: Benchmark, executor: Executor | None = None, *,
                  evaluate_only: bool = False, reference: Path | None = None,
                  include: list[Path] = (), publish: SkillLibrary | None = None,
                  quiet: bool = False, report: bool = True) -> Path:
    """Run the benchmark and write its report into ``bench.out``; returns report.md.

    A job whose result ``out/jobs`` holds for the same settings is reused (``bench.fresh``
    retrains), so a stopped run resumes. ``evaluate_only`` trains nothing: it evaluates the
    published masters of every (task, method, seed) at the budget (SAC's rows from the
    ``reference`` report.json); ``include`` adds the rows of earlier reports that this run does
    not train; ``publish`` publishes every trained master into that library (a master whose
    saved result is reused but whose export is gone is then trained again). Without ``report``
    the jobs run and are saved, nothing more (a long benchmark split into parts, across
    sessions or machines; a last run with ``report`` writes the report from the saved jobs);
    returns ``out/jobs``.
    """
    from evaluation.downstream_report import build_report, read_job_rows, write_downstream_report

    executor = executor or Executor("process", 2)
    if publish is not None and evaluate_only:
        raise InvalidInputError("publish and evaluate_only exclude each other")
    if not report and (publish is not None or evaluate_only or include):
        raise InvalidInputError("without a report a run only trains and saves its jobs: no "
                                "publish, evaluate_only or include")
    jobs = plan_jobs(bench)
    # earlier reports are read before anything runs: a bad one is refused, not found at the end
    included = [(path, read_job_rows(path, lambda task, method: True)) for path in include]
    reference_rows = []
    if evaluate_only:
        lib = bench.library_store()
        jobs = [j for j in jobs if j["method"] != "sac"]
        for job in jobs:
            if job["master"] is not None:
                job["version"] = _published_version(lib, job)
        if reference is not None:
            tasks = {j["task"] for j in jobs}
            reference_rows = read_job_rows(reference,
                                           lambda task, method: task in tasks and method == "sac")
    done = {}
    if not (evaluate_only or bench.fresh):
        for index, job in enumerate(jobs):
            saved = saved_result(job["result_path"], _signature(job))
            exported = (job["export_dir"] is None or publish is None
                        or (Path(job["export_dir"]) / "export.json").is_file())
            if saved is not None and exported:  # to publish a master whose export is gone:
                # trained again
                done[index] = saved
    todo = [j for i, j in enumerate(jobs) if i not in done]
    if done and not quiet:
        print(f"downstream: {len(done)} of {len(jobs)} jobs already done in "
              f"{bench.out / 'jobs'}, reused (fresh retrains them)", file=sys.stderr)
    start = time.perf_counter()

    def body(job: dict[str, Any]):
        if job["method"].endswith("-baselines"):
            return baseline_job
        return evaluate_job if evaluate_only else run_job

    work = [Job(body(job), {"job": job}, _reads(job),
                job["export_dir"] if body(job) is run_job else None) for job in todo]

    def finished(index: int, result: dict) -> None:  # saved as each is done: a stop resumes
        if body(todo[index]) is not evaluate_job:
            save_result(todo[index]["result_path"], _signature(todo[index]), result)

    computed = executor.run(work, None if quiet else "downstream", finished)
    ran = dict(zip([*done, *(i for i in range(len(jobs)) if i not in done)],
                   [*done.values(), *computed]))
    pairs = [(job, ran[i]) for i, job in enumerate(jobs)]
    if not evaluate_only:  # the masters still rising at the budget train on past it
        past = plan_past_budget(bench, *map(list, zip(*pairs))) if pairs else []
        pairs += zip(past, _run_cached(bench, past, run_job, _signature, executor,
                                       None if quiet else "past the budget"))
    if not report:
        return bench.out / "jobs"
    results = []
    for job, result in pairs:
        # a baseline job's rows: the picked ones of its family's baselines
        results += ([r for r in result["rows"] if r["method"] in job["picked"]]
                    if "rows" in result else [result])
    results += reference_rows
    ran = {(r["task"], r["method"], r["seed"]) for r in results}
    for _, rows in included:
        rows = [r for r in rows if (r["task"], r["method"], r["seed"]) not in ran]
        ran |= {(r["task"], r["method"], r["seed"]) for r in rows}
        results += rows
    coverage = _run_cached(bench, plan_coverage(bench, results), coverage_job,
                           _coverage_signature, executor, None if quiet else "coverage")
    shortcuts = _run_cached(bench, plan_shortcuts(bench, sorted({r["task"] for r in results})),
                            shortcut_job, _shortcut_signature, executor,
                            None if quiet else "shortcuts")
    report = build_report(results, {
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "wall_seconds": time.perf_counter() - start, "seeds": sorted({r["seed"] for r in results}),
        "hold": bench.hold, "eval_episodes": len(bench.heldout_seeds()),
        "quick": bool(bench.quick),
        "executor": executor.kind, "jobs": executor.jobs, "versions": bench.versions,
        # null: SAC extended to each library's pretraining + budget (:func:`sac_budgets`)
        "sac_extend": 1 if bench.quick else bench.sac_extend,
        "extended": [] if bench.quick else sorted(bench.extended() & {r["task"] for r in results}),
        "included": [str(p) for p in include]}, coverage, shortcuts)
    if evaluate_only:
        # exact for masters whose published figures were measured through onnxruntime;
        # within rollout noise for those measured through torch (Box actions: ~1e-6 apart)
        checked = [r for r in results if "recorded_success" in r]
        diffs = [abs(r["curve"][-1]["success"] - r["recorded_success"]) for r in checked]
        report["evaluate_only"] = True
        report["reproduced"] = {"masters": len(checked), "exact": sum(d == 0 for d in diffs),
                                "max_abs_diff": max(diffs, default=0.0)}
    md = write_downstream_report(report, bench.out)
    if publish is not None:
        for job in jobs:
            if job["export_dir"] is not None:
                version = publish.publish(job["export_dir"], job["master"])
                print(json.dumps({"published": f"{job['master']}@{version}",
                                  "seed": job["seed"]}))
    return md


def _run_cached(bench: Benchmark, planned: list[dict], fn,
                signature: tuple[str, ...] | Callable[[dict], dict],
                executor: Executor, progress: str | None) -> list[dict]:
    """Run the planned jobs of a later phase (past the budget, coverage, shortcuts) that
    ``out/jobs`` does not hold for the same settings (``signature``: the job's keys that tell,
    or a function of the job); every result, in plan order."""
    def sign(job: dict) -> dict:
        return signature(job) if callable(signature) else {k: job[k] for k in signature}

    found = {i: saved_result(j["result_path"], sign(j)) for i, j in enumerate(planned)}
    found = {i: r for i, r in found.items() if r is not None and not bench.fresh}
    todo = [j for i, j in enumerate(planned) if i not in found]
    work = [Job(fn, {"job": job}, _reads(job) if "skills" in job else {}) for job in todo]

    def finished(index: int, result: dict) -> None:
        save_result(todo[index]["result_path"], sign(todo[index]), result)

    computed = iter(executor.run(work, progress, finished))
    return [found[i] if i in found else next(computed) for i in range(len(planned))]
