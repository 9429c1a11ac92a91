"""Time and peak memory of the spectral judges: label 1k, 5k and 20k segments against 2k references.

    python bench/judge_scaling.py [--sizes 1000,5000,20000] [--references 2000]

Each (judge, size) runs in a fresh subprocess: N = 4 skills of 2-D-feature blobs (4-D segment
features, as mean and std of two feature dims); ``--references`` of them fit the judge, then
``size`` others are labelled. The inductive judge (the protocol) fits once and labels each segment
on its own; the transductive one (the ablation) clusters references and segments together in
``label``. Peak memory is the subprocess's maximum resident set size above its size after
imports. Prints one JSON line. Target: 20k segments against 2k references labelled in <= 2 s.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

from skilllib.cli.usage import report_errors

CHILD = r"""
import json, resource, sys, time
import numpy as np
from evaluation.judge import make_judge
kind, n, n_ref = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
rng = np.random.default_rng(0)
centres = rng.normal(scale=6.0, size=(4, 4))
labels = rng.integers(4, size=n + n_ref)
points = centres[labels] + rng.normal(size=(n + n_ref, 4))
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
start = time.perf_counter()
judge = make_judge(kind, 4).fit(points[:n_ref], labels[:n_ref])
fit_s = time.perf_counter() - start
start = time.perf_counter()
out = judge.label(points[n_ref:])
label_s = time.perf_counter() - start
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"judge": kind, "segments": n, "references": n_ref, "fit_s": round(fit_s, 3),
                  "label_s": round(label_s, 3), "peak_extra_mib": round((after - before) / 1024, 1),
                  "purity": judge.purity, "accuracy": float(np.mean(out == labels[n_ref:])),
                  "no_skill_share": float(np.mean(out == -1))}))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000,5000,20000")
    parser.add_argument("--references", type=int, default=2000)
    parser.add_argument("--judges", default="inductive,transductive")
    args = parser.parse_args()
    rows = []
    for kind in args.judges.split(","):
        for n in (int(s) for s in args.sizes.split(",")):
            out = subprocess.run([sys.executable, "-c", CHILD, kind, str(n),
                                  str(args.references)], capture_output=True, text=True,
                                 check=True)
            rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    print(json.dumps({"bench": "judge_scaling", "results": rows}))


if __name__ == "__main__":
    sys.exit(report_errors(main))
