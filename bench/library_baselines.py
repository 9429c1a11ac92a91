"""What the shipped libraries give a downstream task with no learning: each family's three
baselines (``meta.baselines``: random switching, the best primitive held alone, the scripted
oracle, an LTS library's latent oracle) chosen on validation episodes and evaluated on the benchmark's held-out ones, and
each target's best primitive alone.

    python bench/library_baselines.py --tasks all --families lts,diayn --episodes 20

prints one JSON line per (task, library): the three baselines' held-out success and the
oracle's choice per target. docs/history/round-26.md records the figures.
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
    parser.add_argument("--tasks", default="all", help="comma-separated task names, or all "
                        "(the dense tasks of the current edition: a sparse twin has the same "
                        "success)")
    parser.add_argument("--families", default="lts,diayn")
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args()

    import skilllib
    from export.benchmark import HELDOUT_SEED, LATENT_EPISODES, validation_seeds
    from meta.baselines import library_baselines
    from skilllib.downstream import EDITION, library_env, resolve_task, task_ids

    tasks = ([t for t in task_ids(EDITION) if "Sparse" not in t] if args.tasks == "all"
             else [resolve_task(t) for t in args.tasks.split(",")])
    held_out = [HELDOUT_SEED + e for e in range(args.episodes)]
    lib = skilllib.pretrained()
    for task in tasks:
        for family in args.families.split(","):
            skills = lib.load(f"{library_env(task)}/{family}")
            start = time.perf_counter()
            found = library_baselines(skills, task, validation_seeds(0, args.episodes),
                                      held_out, latent=family.split("-")[0] == "lts",
                                      latent_episodes=LATENT_EPISODES)
            print(json.dumps({"task": task, "skills": skills.label,
                              **{k: round(b["success"], 4) for k, b in found.items()},
                              "oracle_choice": found["oracle"]["chosen"],
                              "seconds": round(time.perf_counter() - start, 1)}), flush=True)


if __name__ == "__main__":
    main()
