"""The downstream masters' learner search: one (task, library, mode, learner, settings) trained
on training seeds and scored on their validation episodes (never the held-out ones).

    python bench/master_learners.py --task HalfCheetahVelocityScheduleSparse --skills \
        halfcheetah/lts --mode select --learner dqn --seeds 0,1,2 --set learning_rate=1e-3

prints one JSON object: the settings, every seed's validation success at each checkpoint, the
mean over seeds at the budget and the wall time. docs/history/round-26.md records the search.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", required=True)
    parser.add_argument("--skills", required=True, help="NAME[@VERSION] of the shipped library")
    parser.add_argument("--mode", required=True)
    parser.add_argument("--learner", default="ppo")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--budget", type=int, default=None, help="base env steps (default: "
                        "the benchmark's for the task)")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--hold", type=int, default=10)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--label", default="")
    args = parser.parse_args()

    import torch

    torch.set_num_threads(1)
    import skilllib
    from export.benchmark import BUDGETS, CHECKPOINTS, DEFAULT_BUDGET, validation_seeds
    from meta.downstream import train_master
    from skilllib.downstream import resolve_task, task_name
    from skilllib.store import parse_reference

    task = resolve_task(args.task)
    budget = args.budget or BUDGETS.get(task_name(task), DEFAULT_BUDGET)
    overrides = {}
    for item in args.set:
        key, _, value = item.partition("=")
        overrides[key] = json.loads(value) if value[:1] not in "abcdefghijklmnopqrstuvwxyz" \
            or value in ("true", "false", "null") else value
    skills = skilllib.pretrained().load(*parse_reference(args.skills))
    checkpoints = sorted({int(budget * f) for f in CHECKPOINTS})
    runs = []
    start = time.perf_counter()
    for seed in [int(s) for s in args.seeds.split(",")]:
        t0 = time.perf_counter()
        result = train_master(skills, task, args.mode, budget, checkpoints, seed,
                              validation_seeds(seed, args.episodes), hold=args.hold,
                              learner=args.learner, **overrides)
        runs.append({"seed": seed, "curve": [[p["steps"], p["success"]]
                                             for p in result["curve"]],
                     "seconds": round(time.perf_counter() - t0, 1)})
    final = [r["curve"][-1][1] for r in runs]
    print(json.dumps({"label": args.label, "task": task, "skills": skills.label,
                      "mode": args.mode, "learner": args.learner, "settings": overrides,
                      "budget": budget, "validation_success": sum(final) / len(final),
                      "per_seed": final, "runs": runs,
                      "wall_seconds": round(time.perf_counter() - start, 1)}))


if __name__ == "__main__":
    main()
