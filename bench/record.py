"""Run a benchmark and keep its JSON line as the latest result, for docs/results.md.

    python bench/record.py NAME [--note TEXT] -- python bench/train_throughput.py --steps 6000

writes ``bench/results/NAME.json``: ``{"command", "date", "machine", "wall_seconds",
"result"}``, the result being the last line the command printed (a JSON object). Then
``python bench/results_page.py`` writes docs/results.md from these files and the shipped
manifests.
"""

from __future__ import annotations

import json
import platform
import shlex
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def machine() -> str:
    """The CPU model and core count, e.g. 'AMD EPYC 7B13, 2 cores'."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import os

    return f"{model}, {os.cpu_count()} cores"


def main(argv: list[str]) -> int:
    note = None  # what the reader should know of the run (e.g. what else ran beside it)
    if len(argv) > 2 and argv[1] == "--note":
        note, argv = argv[2], [argv[0], *argv[3:]]
    if len(argv) < 3 or argv[1] != "--" or not argv[0].replace("_", "").isalnum():
        print("usage: python bench/record.py NAME [--note TEXT] -- COMMAND ...", file=sys.stderr)
        return 2
    name, command = argv[0], argv[2:]
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    wall = time.perf_counter() - start
    sys.stderr.write(done.stderr)
    lines = [line for line in done.stdout.splitlines() if line.strip()]
    if done.returncode != 0 or not lines:
        print(f"skilllib: error: {shlex.join(command)} exited {done.returncode} "
              f"with {len(lines)} lines of output", file=sys.stderr)
        return 1
    result = json.loads(lines[-1])
    RESULTS.mkdir(exist_ok=True)
    record = {"command": shlex.join(command), "date": datetime.now(timezone.utc).isoformat(
        timespec="seconds"), "machine": machine(), "wall_seconds": round(wall, 1),
        "result": result, **({"note": note} if note else {})}
    (RESULTS / f"{name}.json").write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
    print(json.dumps({"recorded": str(RESULTS / f"{name}.json")}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
