"""Table 1 from the shipped library, every version (seed) of each entry pooled per cell.

    python bench/table1_pooled.py [--trials 10] [--envs mountaincar,pendulum,cartpole,halfcheetah,hopper]

``skilllib table1 --versions all`` into a temporary folder (the process executor, all cores),
then one JSON line: the trials per pair and seed, the wall time, and the report's Table 1 cells
(what docs/results.md shows, via ``bench/record.py table1``).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from evaluation.table1 import TABLE1_ENVS, table1
from skilllib.cli.usage import positive_int, report_errors


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=positive_int, default=10)
    # the paper's four, and the envs shipped beyond the paper
    parser.add_argument("--envs", default=",".join((*TABLE1_ENVS, "hopper")))
    args = parser.parse_args()
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        table1(out, args.envs.split(","), quick=True, trials=args.trials, versions="all")
        report = json.loads(Path(out, "report.json").read_text())
    cells = {env: {"cells": r["cells"]} for env, r in report["envs"].items()}
    print(json.dumps({"bench": "table1_pooled", "trials": args.trials,
                      "wall_seconds": round(time.perf_counter() - start, 1),
                      "document": {"envs": cells}}))


if __name__ == "__main__":
    sys.exit(report_errors(main))
