"""Wall time of two seeds trained one after the other against ``--jobs 2`` (two processes).

    python bench/parallel_seeds.py [--env pendulum] [--steps 20000] [--seeds 0,1]

Both go through the command line, ``skilllib train --seeds S1,S2`` with ``--jobs 1`` (one run
after the other in one process, torch's default threads) and ``--jobs 2`` (one process per
seed, one torch thread each), into temporary folders. Prints one JSON line. Target (issue 9):
parallel <= 0.6x the sequential wall time.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time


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
    args = parser.parse_args()
    common = ["train", "--env", args.env, "--algo", args.algo, "--steps", str(args.steps),
              "--seeds", args.seeds, "--tensorboard", "false", "--progress", "false"]
    with tempfile.TemporaryDirectory() as tmp:
        sequential = _wall([*common, "--jobs", "1", "--out", f"{tmp}/sequential"])
        parallel = _wall([*common, "--jobs", "2", "--out", f"{tmp}/parallel"])
    print(json.dumps({"bench": "parallel_seeds", **vars(args),
                      "sequential_s": round(sequential, 1), "parallel_s": round(parallel, 1),
                      "ratio": round(parallel / sequential, 3)}))


if __name__ == "__main__":
    main()
