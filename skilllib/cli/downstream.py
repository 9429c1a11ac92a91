"""``skilllib downstream``: does a skill library make a new multi-phase task cheaper?

The benchmark itself is :mod:`export.benchmark` (a Python API); this module parses the command
line into its :class:`~export.benchmark.Benchmark` and runs it; the report goes to ``--out``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from export.benchmark import BUDGETS, DEFAULT_BUDGET, FAMILIES, METHODS
from skilllib.cli.usage import (
    UsageError,
    add_executor_options,
    executor_from,
    existing_library,
    positive_int,
)
from skilllib.downstream import task_ids

__all__ = ["add_downstream_command", "run_downstream"]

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
    p.add_argument("--methods", default="all", help=f"comma-separated, or all (with the default "
                                                    f"families: {', '.join(METHODS)})")
    p.add_argument("--families", default=",".join(FAMILIES),
                   help="comma-separated library families to drive, ENV/FAMILY in --library: "
                        "lts, diayn, or a variant of one (lts-spread: cartpole/lts-spread on "
                        "the CartPole tasks); each adds FAMILY-MODE masters and the "
                        "FAMILY-random, FAMILY-best-primitive and FAMILY-oracle baselines")
    p.add_argument("--seeds", default="0,1,2,3,4", help="comma-separated seeds (five by "
                   "default: what rliable's intervals need)")
    add_executor_options(p, 2, "(task, method, seed) jobs")
    p.add_argument("--library", type=Path, help="skill library root (default: the shipped one)")
    p.add_argument("--versions", choices=("latest", "per-seed"), default="latest",
                   help="latest: every seed's master drives the latest version; per-seed: the "
                        "version trained with the run's seed")
    p.add_argument("--hold", type=positive_int, default=10, help="base steps per decision")
    p.add_argument("--episodes", type=positive_int, default=20,
                   help="held-out episodes per checkpoint")
    p.add_argument("--sac-extend", type=positive_int, default=None, metavar="BUDGETS",
                   help="SAC from scratch on the tasks where the libraries beat it (--extend; "
                        "by default CartPole's two and HalfCheetah's two) trains this many "
                        "budgets (1: the budget only; default: to the pretraining of the "
                        "most pretrained library driven there plus the budget, in whole "
                        "budgets: a master's cost counted whole); the masters still rising at "
                        "the budget there train again as far")
    p.add_argument("--extend", metavar="TASKS", default=None,
                   help="comma-separated tasks (ids or names, a user's too) on which SAC from "
                        "scratch and the masters still rising train on past the budget, or "
                        "none (default: export.benchmark.EXTENDED)")
    p.add_argument("--quick", action="store_true",
                   help="a smoke run of every part: one seed (the first), a sixteenth of every "
                        "budget, 10 held-out episodes at two checkpoints, SAC not extended")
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
    p.add_argument("--no-report", action="store_true",
                   help="run and save the jobs only, no report (a long benchmark in parts, "
                        "e.g. --tasks or --methods at a time across sessions or machines "
                        "sharing OUT; a last run without it writes the report from the saved "
                        "jobs)")
    p.add_argument("--out", type=Path, default=Path("reports/downstream"))
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")




def run_downstream(args: argparse.Namespace) -> int:
    """Run ``downstream``: its options as an :class:`export.benchmark.Benchmark`, run by
    :func:`export.benchmark.run_benchmark`; returns the exit code."""
    from export.benchmark import Benchmark, run_benchmark

    executor = executor_from(args)
    if args.publish and args.evaluate_only:
        raise UsageError("--publish and --evaluate-only exclude each other")
    if args.no_report and (args.publish or args.evaluate_only or args.include):
        raise UsageError("--no-report only trains and saves jobs: it excludes --publish, "
                         "--evaluate-only and --include")
    if args.publish and args.library is None:  # the shipped library is only read unless named
        raise UsageError("--publish writes each master beside the skills it drives: name their "
                         "library with --library (the shipped one: --library "
                         "skilllib/pretrained)")
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    except ValueError:
        raise UsageError(f"--seeds {args.seeds!r}: expected comma-separated integers") from None

    def listed(text: str) -> list[str] | str:
        return text if text == "all" else text.split(",")

    bench = Benchmark(out=args.out, tasks=listed(args.tasks), methods=listed(args.methods),
                      seeds=seeds, budget=args.budget, library=args.library,
                      versions=args.versions, hold=args.hold, episodes=args.episodes,
                      sac_extend=args.sac_extend, quick=args.quick,
                      extend_tasks=(None if args.extend is None else [] if args.extend == "none"
                                    else args.extend.split(",")),
                      budget_scale=args.budget_scale, fresh=args.fresh,
                      families=[f.strip() for f in args.families.split(",") if f.strip()])
    publish = existing_library(args.library, create=True) if args.publish else None
    md = run_benchmark(bench, executor, evaluate_only=args.evaluate_only,
                       reference=args.reference, include=args.include, publish=publish,
                       quiet=args.quiet, report=not args.no_report)
    if args.no_report:
        print(f"downstream: the jobs are saved in {md} (no report: a run without --no-report "
              f"writes it)")
        return 0
    print(md.read_text())
    return 0
