"""Time and peak memory of the spectral judge for 1k, 5k and 20k segments.

    python bench/judge_scaling.py [--sizes 1000,5000,20000]

Each size runs in a fresh subprocess: N = 4 skills of 2-D-feature blobs (4-D segment features,
as mean and std of two feature dims), a quarter of the points as references, the rest judged
together with them. Peak memory is the subprocess's maximum resident set size above the same
process's size after imports. Prints one JSON line. Target: 20k in <= 30 s and <= 2 GiB.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

CHILD = r"""
import json, resource, sys, time
import numpy as np
from evaluation.judge import SpectralJudge
n = int(sys.argv[1])
rng = np.random.default_rng(0)
centres = rng.normal(scale=6.0, size=(4, 4))
labels = rng.integers(4, size=n)
points = centres[labels] + rng.normal(size=(n, 4))
n_ref = n // 4
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
start = time.perf_counter()
judge = SpectralJudge(4).fit(points[:n_ref], labels[:n_ref])
fit_s = time.perf_counter() - start
start = time.perf_counter()
out = judge.label(points[n_ref:])
label_s = time.perf_counter() - start
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"segments": n, "fit_s": round(fit_s, 2), "label_s": round(label_s, 2),
                  "peak_extra_mib": round((after - before) / 1024, 1),
                  "peak_rss_mib": round(after / 1024, 1), "purity": judge.purity,
                  "accuracy": float(np.mean(out == labels[n_ref:]))}))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000,5000,20000")
    args = parser.parse_args()
    rows = []
    for n in (int(s) for s in args.sizes.split(",")):
        out = subprocess.run([sys.executable, "-c", CHILD, str(n)], capture_output=True,
                             text=True, check=True)
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    print(json.dumps({"bench": "judge_scaling", "results": rows}))


if __name__ == "__main__":
    main()
