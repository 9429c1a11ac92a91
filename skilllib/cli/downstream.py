"""``skilllib downstream``: does a skill library make a new multi-phase task cheaper?

Every (task, method, seed) job trains on the task for the task's budget of base env steps and
evaluates its deterministic policy on held-out episodes at fixed checkpoints; the jobs run
through the evaluation executors (serial, process, Ray); the report goes to ``--out``.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from skilllib.cli.usage import UsageError, existing_library, positive_int
from skilllib.downstream import TASKS, task_ids

__all__ = ["BUDGETS", "CHECKPOINTS", "METHODS", "add_downstream_command", "coverage_job",
           "library_env", "master_name", "plan_coverage", "plan_jobs", "run_downstream",
           "run_job"]

#: base env steps per method, by task (dense and sparse alike)
BUDGETS = {"HalfCheetahVelocitySchedule": 200_000, "CartPolePositionSchedule": 200_000,
           "PendulumModeSchedule": 100_000, "MountainCarWaypoints": 100_000}
#: shares of the budget at which every job is evaluated
CHECKPOINTS = (0.05, 0.125, 0.25, 0.5, 1.0)
#: the tasks on which SAC from scratch goes on past the budget (``--sac-extend`` budgets; its
#: checkpoints give both figures): does learning from scratch ever catch up?
EXTENDED = ("skilllib/HalfCheetahVelocityScheduleSparse-v0",)
#: method -> (library algorithm, master mode); sac learns from scratch
METHODS = {"sac": (None, None), "diayn-select": ("diayn", "select"),
           "lts-select": ("lts", "select"), "diayn-weights": ("diayn", "weights"),
           "lts-weights": ("lts", "weights"), "lts-latent": ("lts", "latent"),
           "lts-latent-flat": ("lts", "latent-flat")}
#: task -> the env key of the skill libraries it uses
LIBRARY_ENV = {"HalfCheetahVelocitySchedule": "halfcheetah", "CartPolePositionSchedule":
               "cartpole", "PendulumModeSchedule": "pendulum",
               "MountainCarWaypoints": "mountaincar-continuous"}
HELDOUT_SEED = 1_000_000  # held-out episodes reset from HELDOUT_SEED + e (training: seed + env)


def add_downstream_command(sub) -> None:
    """Register ``downstream`` on an argparse subparsers object."""
    p = sub.add_parser("downstream", help="masters over skill libraries against SAC from "
                                          "scratch on switching tasks, with a report")
    p.add_argument("--tasks", default="all",
                   help=f"comma-separated task ids or names, or all ({', '.join(task_ids())}); "
                        f"any gymnasium id of a SwitchingTask too, e.g. my_pkg.tasks:MyTask-v0 "
                        f"(imports my_pkg.tasks), over the libraries ENV/lts and ENV/diayn of "
                        f"its env in --library")
    p.add_argument("--budget", type=positive_int,
                   help=f"base env steps per job on every task (default: "
                        f"{', '.join(f'{k} {v}' for k, v in BUDGETS.items())}; "
                        f"{DEFAULT_BUDGET} for any other task)")
    p.add_argument("--methods", default="all", help=f"comma-separated, or all "
                                                    f"({', '.join(METHODS)})")
    p.add_argument("--seeds", default="0,1,2", help="comma-separated seeds")
    p.add_argument("--jobs", type=positive_int, default=2, help="jobs at once (process executor)")
    p.add_argument("--executor", choices=("serial", "process", "ray"), default="process")
    p.add_argument("--ray-address", help="ray.init(address=...) of a running cluster")
    p.add_argument("--library", type=Path, help="skill library root (default: the shipped one)")
    p.add_argument("--versions", choices=("latest", "per-seed"), default="latest",
                   help="latest: every seed's master drives the latest version; per-seed: the "
                        "version trained with the run's seed")
    p.add_argument("--hold", type=positive_int, default=10, help="base steps per decision")
    p.add_argument("--episodes", type=positive_int, default=20,
                   help="held-out episodes per checkpoint")
    p.add_argument("--sac-extend", type=positive_int, default=4,
                   help="SAC from scratch on the sparse HalfCheetah task trains this many "
                        "budgets (1: the budget only)")
    p.add_argument("--quick", action="store_true",
                   help="one seed (the first), a quarter of every budget, SAC not extended")
    p.add_argument("--budget-scale", type=float, default=1.0, help=argparse.SUPPRESS)
    p.add_argument("--publish", action="store_true",
                   help="publish every trained master into --library (named: the shipped one "
                        "is only written as --library skilllib/pretrained) as "
                        "ENV/METHOD-TASK-master, one version per seed")
    p.add_argument("--evaluate-only", action="store_true",
                   help="train nothing: evaluate the published masters of every (task, method, "
                        "seed) at the budget on the held-out episodes (their curves from their "
                        "manifests); SAC's rows come from --reference")
    p.add_argument("--reference", type=Path,
                   help="with --evaluate-only: a report.json whose SAC rows to show beside")
    p.add_argument("--include", type=Path, action="append", default=[], metavar="REPORT",
                   help="an earlier report.json whose (task, method, seed) rows this run does "
                        "not train join the report (repeatable; the first holding a row wins)")
    p.add_argument("--fresh", action="store_true",
                   help="retrain every job (default: a job whose result OUT/jobs holds for the "
                        "same settings is reused, so a stopped run resumes)")
    p.add_argument("--out", type=Path, default=Path("reports/downstream"))
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")


def _pick(text: str, known: list[str], what: str) -> list[str]:
    if text == "all":
        return list(known)
    picked = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in picked if t not in known]
    if bad or not picked:
        raise UsageError(f"--{what} {text!r}: unknown {', '.join(map(repr, bad)) or 'none'}; "
                         f"known: {', '.join(known)}")
    return picked


DEFAULT_BUDGET = 100_000  # base env steps for a task outside BUDGETS (``--budget`` sets it)
#: the built-in tasks' short names (a user's task: its id's own name, lower case)
SHORT = {"HalfCheetahVelocitySchedule": "halfcheetah-velocity",
         "CartPolePositionSchedule": "cartpole-position",
         "PendulumModeSchedule": "pendulum-mode",
         "MountainCarWaypoints": "mountaincar-waypoints"}


def _task_id(text: str) -> str:
    """A built-in task's id (from its id or bare name), or any gymnasium id of a
    :class:`skilllib.downstream.SwitchingTask` (``my_pkg.tasks:MyTask-v0`` imports
    ``my_pkg.tasks`` first)."""
    if text in task_ids():
        return text
    for name in TASKS:  # a bare name like HalfCheetahVelocitySchedule or ...Sparse
        for variant in ("", "Sparse"):
            if text == f"{name}{variant}":
                return f"skilllib/{name}{variant}-v0"
    import gymnasium as gym

    from skilllib.downstream import SwitchingTask

    try:
        task = gym.make(text)
    except Exception as err:  # an unknown id, a module that does not import: name it
        raise UsageError(f"--tasks: unknown task {text!r} ({type(err).__name__}: {err}); "
                         f"known: {', '.join(task_ids())}, or the gymnasium id of a "
                         f"SwitchingTask (MODULE:Name-vN imports MODULE)") from None
    inner = task.unwrapped
    task.close()
    if not isinstance(inner, SwitchingTask):
        raise UsageError(f"--tasks: {text!r} is a {type(inner).__name__}, not a "
                         f"skilllib.downstream.SwitchingTask")
    return text


def _name(task_id: str) -> str:
    """``skilllib/CartPolePositionScheduleSparse-v0`` -> ``CartPolePositionSchedule``;
    ``my_pkg.tasks:MyTask-v0`` -> ``MyTask``."""
    bare = task_id.rpartition(":")[2].split("/")[-1]
    return re.sub(r"-v\d+$", "", bare).removesuffix("Sparse")


def _sparse(task_id: str) -> bool:
    return bool(re.search(r"Sparse-v\d+$", task_id)) and task_id in task_ids()


def _short(task_id: str) -> str:
    """``skilllib/HalfCheetahVelocityScheduleSparse-v0`` -> ``halfcheetah-velocity-sparse``; a
    user's task: its name in lower case, e.g. ``mytask``."""
    name = _name(task_id)
    if task_id in task_ids():
        return SHORT[name] + ("-sparse" if _sparse(task_id) else "")
    bare = re.sub(r"-v\d+$", "", task_id.rpartition(":")[2].split("/")[-1])
    return re.sub(r"[^a-z0-9._-]", "", bare.lower())


def library_env(task_id: str) -> str:
    """The env name of the skill libraries a task uses (``ENV/lts``, ``ENV/diayn``): the
    built-in table's, else the short name of the task's own env spec."""
    name = _name(task_id)
    if task_id in task_ids():
        return LIBRARY_ENV[name]
    import gymnasium as gym

    task = gym.make(task_id)
    try:
        return task.unwrapped.env_spec.key
    finally:
        task.close()


def master_name(task_id: str, method: str, env: str | None = None) -> str:
    """The library name of a downstream master, e.g. ``halfcheetah/lts-latent-velocity-sparse-
    master`` for ``lts-latent`` on the sparse HalfCheetah task; ``pointmass/lts-select-mytask-
    master`` for a user's task over ``pointmass`` libraries."""
    env = env or library_env(task_id)
    short = _short(task_id)
    task = short.split("-", 1)[1] if task_id in task_ids() else short
    return f"{env}/{method}-{task}-master"


def _published_version(lib, job: dict) -> int:
    """The published master of one job: its name's version trained with the job's seed on the
    job's skills."""
    name = job["master"]
    skills_name, skills_version = job["skills"].split("@")
    for version in lib.versions(name):
        m = lib.manifest(name, version)
        if m["training"]["seed"] == job["seed"] and (m["skills"]["name"], m["skills"][
                "version"]) == (skills_name, int(skills_version)):
            return version
    raise UsageError(f"--evaluate-only: {name} has no version trained with seed {job['seed']} "
                     f"on {job['skills']} in {lib.root} (publish one with --publish)")


def evaluate_job(job: dict[str, Any]) -> dict[str, Any]:
    """One published master re-evaluated at the budget (the job's result, no training)."""
    from meta.downstream import DownstreamMetaEnv, load_downstream_master
    from skilllib.downstream import run_episodes
    from skilllib.store import SkillLibrary, parse_reference

    start = time.perf_counter()
    lib = SkillLibrary(job["library"], read_only=True)
    skills = lib.load(*parse_reference(job["skills"]))
    manifest, act = load_downstream_master(lib, job["master"], job["version"], skills)
    result = run_episodes(lambda: DownstreamMetaEnv(skills, job["task"], job["mode"],
                                                    job["hold"]), act, job["eval_seeds"])
    curve = [dict(p) for p in manifest["training"]["curve"]]
    recorded = next(p for p in curve if p["steps"] == job["budget_steps"])
    recorded["success"] = sum(result["success"]) / len(result["success"])
    recorded["return"] = sum(result["return"]) / len(result["return"])
    keep = ("task", "method", "seed", "budget_steps", "pretrain_steps", "skills")
    return {**{k: job[k] for k in keep}, "curve": curve,
            "trained_steps": manifest["training"]["steps"],
            "recorded_success": manifest["metrics"]["heldout_success"],
            "wall_seconds": time.perf_counter() - start}


def _version_for(lib, name: str, seed: int, versions: str) -> int:
    if versions == "latest":
        return lib.resolve(name)
    for v in lib.versions(name):
        if lib.manifest(name, v)["training"]["seed"] == seed:
            return v
    raise UsageError(f"--versions per-seed: {name} has no version trained with seed {seed}")


def plan_jobs(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Every (task, method, seed) job, checked before any runs."""
    tasks = ([*task_ids()] if args.tasks == "all"
             else [_task_id(t.strip()) for t in args.tasks.split(",") if t.strip()])
    methods = _pick(args.methods, list(METHODS), "methods")
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    except ValueError:
        raise UsageError(f"--seeds {args.seeds!r}: expected comma-separated integers") from None
    if not seeds or len(set(seeds)) != len(seeds):
        raise UsageError(f"--seeds {args.seeds!r}: expected distinct integers")
    if args.quick:
        seeds = seeds[:1]
    scale = (0.25 if args.quick else 1.0) * args.budget_scale
    if not scale > 0:
        raise UsageError(f"--budget-scale must be > 0, got {args.budget_scale}")
    lib = existing_library(args.library, read_only=True)
    jobs = []
    if args.budget is not None and args.budget < 1000:
        raise UsageError(f"--budget must be >= 1000 base env steps, got {args.budget}")
    for task_id in tasks:
        given = args.budget or BUDGETS.get(_name(task_id), DEFAULT_BUDGET)
        budget = max(1000, int(given * scale))
        env = library_env(task_id)
        for method in methods:
            algorithm, mode = METHODS[method]
            extend = (args.sac_extend if method == "sac" and task_id in EXTENDED
                      and not args.quick else 1)
            checkpoints = sorted({int(budget * f) for f in CHECKPOINTS}
                                 | {budget * k for k in range(2, extend + 1)})
            for seed in seeds:
                job = {"task": task_id, "method": method, "seed": seed, "budget_steps": budget,
                       "train_steps": budget * extend, "checkpoints": checkpoints,
                       "hold": args.hold, "mode": mode, "library": str(lib.root),
                       "eval_seeds": [HELDOUT_SEED + e for e in range(args.episodes)],
                       "skills": None, "pretrain_steps": None, "export_dir": None,
                       "master": None,
                       "result_path": str(args.out / "jobs" / f"{_short(task_id)}-{method}"
                                                              f"-seed{seed}.json")}
                if algorithm is not None:
                    name = f"{env}/{algorithm}"
                    job["master"] = master_name(task_id, method, env)
                    version = _version_for(lib, name, seed, args.versions)
                    job["skills"] = f"{name}@{version}"
                    job["pretrain_steps"] = int(lib.manifest(name, version)["training"]["steps"])
                    job["export_dir"] = str(args.out / "masters" / f"{_short(task_id)}-{method}"
                                                                   f"-seed{seed}")
                jobs.append(job)
    # the longest first, so that two workers finish together
    return sorted(jobs, key=lambda j: -j["train_steps"] * (4 if j["method"] == "sac" else 1))


def run_job(job: dict[str, Any]) -> dict[str, Any]:
    """Train and evaluate one (task, method, seed): the job's result for the report."""
    import torch

    from skilllib.store import SkillLibrary, parse_reference

    torch.set_num_threads(1)
    start = time.perf_counter()
    if job["method"] == "sac":
        from skilllib.train.downstream import train_sac

        result = train_sac(job["task"], job["train_steps"], job["checkpoints"], job["seed"],
                           job["eval_seeds"])
    else:
        from meta.downstream import train_master

        skills = SkillLibrary(job["library"], read_only=True).load(
            *parse_reference(job["skills"]))
        result = train_master(skills, job["task"], job["mode"], job["train_steps"],
                              job["checkpoints"], job["seed"], job["eval_seeds"],
                              hold=job["hold"], out_dir=job["export_dir"])
    keep = ("task", "method", "seed", "budget_steps", "pretrain_steps", "skills")
    out = {**{k: job[k] for k in keep}, "curve": result["curve"],
           "trained_steps": result["trained_steps"], "wall_seconds": time.perf_counter() - start}
    _save_result(job, out)
    return out


def coverage_job(job: dict[str, Any]) -> dict[str, Any]:
    """What one library holds for one task (``meta.downstream.primitive_coverage``), saved
    under ``job["result_path"]`` and reused by a later run with the same settings."""
    import json

    from meta.downstream import primitive_coverage
    from skilllib.store import SkillLibrary, parse_reference

    path = Path(job["result_path"])
    signature = {k: job[k] for k in ("task", "skills", "seeds", "hold")}
    if path.is_file() and not job["fresh"]:
        try:
            saved = json.loads(path.read_text())
            if saved.get("job") == signature:
                return saved["result"]
        except (OSError, json.JSONDecodeError):
            pass  # recomputed, never trusted
    skills = SkillLibrary(job["library"], read_only=True).load(*parse_reference(job["skills"]))
    result = {"task": job["task"], "skills": job["skills"],
              **primitive_coverage(skills, job["task"], job["seeds"], job["hold"])}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"job": signature, "result": result}))
    tmp.replace(path)
    return result


def plan_coverage(args: argparse.Namespace, results: list[dict[str, Any]],
                  library: str) -> list[dict[str, Any]]:
    """One coverage job per (task family, library version) the results' masters drove (a
    sparse task has its dense twin's rules, so one measurement serves both)."""
    wanted = sorted({(r["task"].replace("Sparse-v0", "-v0"), r["skills"]) for r in results
                     if r.get("skills")})
    episodes = 5 if args.quick else args.episodes
    return [{"task": task, "skills": skills, "hold": args.hold, "library": library,
             "seeds": [HELDOUT_SEED + e for e in range(episodes)], "fresh": bool(args.fresh),
             "result_path": str(args.out / "jobs" / f"coverage-{_short(task)}-"
                                                    f"{skills.replace('/', '-').replace('@', '-v')}"
                                                    f".json")}
            for task, skills in wanted]


#: the settings a finished job's saved result must share with a planned job to stand for it
_SIGNATURE = ("task", "method", "seed", "budget_steps", "train_steps", "checkpoints", "hold",
              "mode", "skills", "eval_seeds")


def _save_result(job: dict[str, Any], result: dict[str, Any]) -> None:
    """A finished job's result beside its settings, written whole or not at all."""
    import json
    import os

    path = Path(job["result_path"])
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text(json.dumps({"job": {k: job[k] for k in _SIGNATURE}, "result": result}))
    os.replace(tmp, path)


def _saved_result(job: dict[str, Any]) -> dict[str, Any] | None:
    """The result saved by an earlier run of the same job (same settings), else None."""
    import json

    path = Path(job["result_path"])
    if not path.is_file():
        return None
    try:
        saved = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None  # an unreadable result is retrained, never trusted
    if saved.get("job") != {k: job[k] for k in _SIGNATURE}:
        return None
    if job["export_dir"] is not None and not (Path(job["export_dir"]) / "export.json").is_file():
        return None  # a master whose export is gone cannot be published: train it again
    return saved["result"]


def run_downstream(args: argparse.Namespace) -> int:
    """Run ``downstream``; returns the exit code."""
    from evaluation.downstream_report import build_report, write_downstream_report
    from evaluation.executors import check_executor, run_chunks

    check_executor(args.executor)
    if args.publish and args.evaluate_only:
        raise UsageError("--publish and --evaluate-only exclude each other")
    if args.publish and args.library is None:  # the shipped library is only read unless named
        raise UsageError("--publish writes each master beside the skills it drives: name their "
                         "library with --library (the shipped one: --library "
                         "skilllib/pretrained)")
    jobs = plan_jobs(args)
    reference_rows = []
    if args.evaluate_only:
        lib = existing_library(args.library, read_only=True)
        jobs = [j for j in jobs if j["method"] != "sac"]
        for job in jobs:
            job["version"] = _published_version(lib, job)
        if args.reference is not None:
            tasks = {j["task"] for j in jobs}
            reference_rows = _report_rows(args.reference,
                                          lambda task, method: task in tasks and method == "sac")
    done = [] if args.evaluate_only or args.fresh else [(j, _saved_result(j)) for j in jobs]
    done = [r for _, r in done if r is not None]
    todo = [j for j in jobs
            if not any((r["task"], r["method"], r["seed"]) == (j["task"], j["method"], j["seed"])
                       for r in done)]
    if done and not args.quiet:
        print(f"downstream: {len(done)} of {len(jobs)} jobs already done in "
              f"{args.out / 'jobs'}, reused (--fresh retrains them)", file=sys.stderr)
    start = time.perf_counter()
    results = done + run_chunks(evaluate_job if args.evaluate_only else run_job, todo,
                                executor=args.executor, workers=args.jobs,
                                address=args.ray_address,
                                progress=None if args.quiet else "downstream")
    results += reference_rows
    ran = {(r["task"], r["method"], r["seed"]) for r in results}
    for path in args.include:
        rows = [r for r in _report_rows(path, lambda task, method: True)
                if (r["task"], r["method"], r["seed"]) not in ran]
        ran |= {(r["task"], r["method"], r["seed"]) for r in rows}
        results += rows
    seeds = sorted({r["seed"] for r in results})
    library = str(existing_library(args.library, read_only=True).root)
    coverage = run_chunks(coverage_job, plan_coverage(args, results, library),
                          executor=args.executor, workers=args.jobs, address=args.ray_address,
                          progress=None if args.quiet else "coverage")
    report = build_report(results, {
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "wall_seconds": time.perf_counter() - start, "seeds": seeds, "hold": args.hold,
        "eval_episodes": args.episodes, "quick": bool(args.quick),
        "executor": args.executor, "jobs": args.jobs, "versions": args.versions,
        "sac_extend": 1 if args.quick else args.sac_extend,
        "included": [str(p) for p in args.include]}, coverage)
    if args.evaluate_only:
        # exact for masters whose published figures were measured through onnxruntime;
        # within rollout noise for those measured through torch (Box actions: ~1e-6 apart)
        checked = [r for r in results if "recorded_success" in r]
        diffs = [abs(r["curve"][-1]["success"] - r["recorded_success"]) for r in checked]
        report["evaluate_only"] = True
        report["reproduced"] = {"masters": len(checked),
                                "exact": sum(d == 0 for d in diffs),
                                "max_abs_diff": max(diffs, default=0.0)}
    md = write_downstream_report(report, args.out)
    if args.publish:
        _publish(args, jobs)
    print(md.read_text())
    return 0


def _publish(args: argparse.Namespace, jobs: list[dict[str, Any]]) -> None:
    import json

    lib = existing_library(args.library, create=True)
    for job in jobs:
        if job["export_dir"] is not None:
            name = job["master"]
            version = lib.publish(job["export_dir"], name)
            print(json.dumps({"published": f"{name}@{version}", "seed": job["seed"]}))


def _report_rows(path: Path, wanted) -> list[dict[str, Any]]:
    """The per-seed results of an earlier report.json, as job results, for the (task, method)
    pairs ``wanted(task, method)`` accepts (the report keeps the return at the budget only)."""
    import json

    if not path.is_file():
        raise UsageError(f"{str(path)!r}: no such report.json")
    try:
        tasks = json.loads(path.read_text())["tasks"]
    except (json.JSONDecodeError, KeyError, TypeError):
        raise UsageError(f"{str(path)!r}: not a downstream report.json") from None
    rows = []
    for task_id, task in tasks.items():
        for method, m in task["methods"].items():
            if not wanted(task_id, method):
                continue
            for s, seed in enumerate(m["seeds"]):
                rows.append({
                    "task": task_id, "method": method, "seed": seed,
                    "budget_steps": m["budget_steps"], "pretrain_steps": m["pretrain_steps"],
                    "skills": m["skills"][s], "trained_steps": m["trained_steps"][s],
                    "wall_seconds": m["wall_seconds"][s],
                    "curve": [{"steps": st, "success": row[s],
                               "return": m["return"][s] if st == m["budget_steps"] else None}
                              for st, row in zip(m["curve"]["steps"], m["curve"]["success"])]})
    return rows
