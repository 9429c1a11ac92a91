"""``skilllib evaluate``, ``skilllib table1`` and ``skilllib report``."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from skilllib.cli.usage import (
    UsageError,
    add_executor_options,
    executor_from,
    existing_library,
    positive_int,
)
from skilllib.store import parse_reference

__all__ = ["add_eval_commands", "run_eval_command"]


def _executor_options(p: argparse.ArgumentParser) -> None:
    add_executor_options(p, None, "trial jobs")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quiet", action="store_true", help="no progress bars on stderr")
    p.add_argument("--judge", choices=("inductive", "transductive"), default="inductive",
                   help="inductive (the protocol) or transductive (the earlier ablation)")
    p.add_argument("--versions", choices=("latest", "all"), default="latest",
                   help="all: judge every version (seed) of each skill name, pooled per cell")


def add_eval_commands(sub) -> None:
    """Register the evaluation subcommands on an argparse subparsers object."""
    ev = sub.add_parser("evaluate", help="every Table 1 cell for one LTS library and its baseline")
    ev.add_argument("--library", type=Path, required=True, help="library root folder")
    ev.add_argument("--skills", required=True, help="LTS skills NAME[@VERSION]")
    ev.add_argument("--baseline", required=True, help="DIAYN skills NAME[@VERSION]")
    ev.add_argument("--skills-master", help="LTS meta-policy NAME[@VERSION]")
    ev.add_argument("--baseline-master", help="DIAYN meta-policy NAME[@VERSION]")
    ev.add_argument("--trials", type=positive_int, default=100,
                    help="seeds per ordered pair and cell")
    ev.add_argument("--warmup", type=int, default=200)
    ev.add_argument("--horizon", type=int, default=500)
    ev.add_argument("--window", type=int, default=100)
    ev.add_argument("--sub-windows", type=int, default=2,
                    help="sub-windows of the ending window, each must carry the target's label")
    ev.add_argument("--hold", type=int, default=50)
    ev.add_argument("--out", type=Path, required=True, help="report folder")
    _executor_options(ev)

    t1 = sub.add_parser("table1", help="the paper's Table 1 end to end, with a report")
    t1.add_argument("--quick", action="store_true",
                    help="10 trials per pair and cell (with --train-missing: small trainings of "
                         "4k steps instead of the full budget)")
    t1.add_argument("--train-missing", action="store_true",
                    help="train and publish (into OUT/library) the entries of every env the "
                         "library lacks, with a stated budget, instead of refusing: masters "
                         "beside copies of the skills found, or a preset's skills too")
    t1.add_argument("--decisions", type=positive_int,
                    help="with --train-missing: meta decisions per master (default: 1024 with "
                         "--quick, 20000 otherwise)")
    t1.add_argument("--envs", help="comma-separated env names, the prefixes of the libraries "
                                   "ENV/lts and ENV/diayn (default: the paper's four)")
    t1.add_argument("--library", type=Path, help="library root (default: the shipped one)")
    t1.add_argument("--trials", type=positive_int,
                    help="seeds per ordered pair and cell (with --train-missing, at most as "
                         "many per pair judge each master trained)")
    t1.add_argument("--out", type=Path, default=Path("reports/table1"), help="report folder")
    _executor_options(t1)

    rp = sub.add_parser("report", help="re-render report.md and figures from a report.json")
    rp.add_argument("--from", dest="source", type=Path, required=True, help="report.json")
    rp.add_argument("--out", type=Path, help="folder (default: beside the report.json)")
    rp.add_argument("--rejudge", type=int, metavar="SEED",
                    help="judge the stored segments again with this clustering seed first")


def run_eval_command(args: argparse.Namespace) -> int:
    """Run ``evaluate``, ``table1`` or ``report``; returns the exit code."""
    if args.command == "report":
        from evaluation.report import render

        print(json.dumps({"report": str(render(args.source, args.out, args.rejudge))}))
        return 0
    executor = executor_from(args)
    if args.command == "table1":
        from evaluation.table1 import table1
        from export.ship import train_missing

        envs = None if not args.envs else [e.strip() for e in args.envs.split(",") if e.strip()]
        if args.decisions is not None and not args.train_missing:
            raise UsageError("--decisions sets the masters --train-missing trains: give both")
        md = table1(args.out, envs, quick=args.quick, library_root=args.library,
                    executor=executor, trials=args.trials, seed=args.seed,
                    train_missing=train_missing if args.train_missing else None,
                    quiet=args.quiet, judge=args.judge,
                    versions=args.versions, decisions=args.decisions)
        print(md.read_text())
        return 0
    from evaluation.evaluate import evaluate
    from evaluation.report import write_report
    from evaluation.transition import TrialConfig

    config = TrialConfig(n_trials=args.trials, warmup=args.warmup, horizon=args.horizon,
                         window=args.window, sub_windows=args.sub_windows, hold=args.hold,
                         seed=args.seed)
    masters = {"lts": parse_reference(args.skills_master) if args.skills_master else None,
               "diayn": parse_reference(args.baseline_master) if args.baseline_master else None}
    start = time.perf_counter()
    existing_library(args.library)
    skills = {"lts": parse_reference(args.skills), "diayn": parse_reference(args.baseline)}
    if args.versions == "all":
        skills = {alg: (name, "all") for alg, (name, _) in skills.items()}
    report = evaluate(str(args.library), skills, masters, config, executor=executor,
                      progress=None if args.quiet else "evaluate", judge=args.judge)
    write_report({report["env"]: report}, args.out,
                 extra={"wall_seconds": time.perf_counter() - start})
    print((args.out / "report.md").read_text())
    return 0
