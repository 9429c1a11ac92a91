"""Wall time of two seeds trained one after the other against ``--jobs 2`` (two processes).

    python bench/parallel_seeds.py [--env pendulum] [--steps 20000] [--seeds 0,1] [--repeats 2]

Both go through the command line, ``skilllib train --seeds S1,S2`` with ``--jobs 1`` (one run
after the other in one process) and ``--jobs 2`` (one process per seed, one torch thread
each), into temporary folders, each command's whole wall time (imports included). Each round
runs both, in turn, alternating which goes first, so that a slow spell of a shared machine
falls on both sides; the best of ``--repeats`` rounds per side. Prints one JSON line with every
round's times. Target (issue 9): parallel <= 0.6x the sequential wall time.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time

from skilllib.cli.usage import report_errors


def _wall(args: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "skilllib.cli", *args], check=True,
                   stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="pendulum")
    parser.add_argument("--algo", default="lts")
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("--repeats", type=int, default=2, help="best of this many rounds")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1, got {args.repeats}")
    common = ["train", "--env", args.env, "--algo", args.algo, "--steps", str(args.steps),
              "--seeds", args.seeds, "--no-tensorboard", "--no-progress"]
    walls: dict[str, list[float]] = {"sequential": [], "parallel": []}
    jobs = {"sequential": "1", "parallel": "2"}
    with tempfile.TemporaryDirectory() as tmp:
        for round_ in range(args.repeats):
            order = ["sequential", "parallel"][:: 1 if round_ % 2 == 0 else -1]
            for side in order:
                out = f"{tmp}/{side}{round_}"
                walls[side].append(_wall([*common, "--jobs", jobs[side], "--out", out]))
    best = {side: min(times) for side, times in walls.items()}
    print(json.dumps({"bench": "parallel_seeds", **vars(args),
                      "sequential_s": round(best["sequential"], 1),
                      "parallel_s": round(best["parallel"], 1),
                      "ratio": round(best["parallel"] / best["sequential"], 3),
                      "rounds": {side: [round(t, 1) for t in times]
                                 for side, times in walls.items()}}))


if __name__ == "__main__":
    sys.exit(report_errors(main))
