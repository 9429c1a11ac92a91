"""Masters trained several ways on the same skill versions, each judged like a shipped one.

    python bench/master_variants.py --env halfcheetah --algo diayn [--versions 17,18]
        [--variants plain,residual,select] [--steps 20000] [--jobs 2]

Each (version, variant) trains a master as ``skilllib meta ship`` does (path mode for LTS,
weights for DIAYN, ``--steps`` decisions, seed 0) and judges it under the Table 1 protocol on
the held-out trials with the smooth controller beside it (``evaluation.master_quality``).
Variants: the recipes of ``meta ship --recipe`` (``export.ship.MASTER_RECIPES``):
``plain`` (PPO from scratch, its last policy), ``residual`` (a correction to the smooth
choice, ``meta.residual``, the best evaluation kept), ``smooth`` (the smooth controller
exported as a master, untrained) and ``select`` (all three, the one judged best on validation
trials). Prints one JSON line per master and, last, the pooled success of
each variant against smooth's (pooled over the versions' trials).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from skilllib import PRETRAINED_ROOT
from skilllib.cli.usage import UsageError, existing_library, positive_int, report_errors

VARIANTS = ("plain", "residual", "smooth", "select")


def _one(job: dict) -> dict:
    from export.ship import master_job

    done = master_job([job["name"], job["version"]], job["algo"], job["steps"], job["seed"],
                      job["trials"], job["variant"], job["library"], job["out"])
    fields = json.loads((Path(job["out"]) / "export.json").read_text())
    f = done["figures"]
    return {"skills": f"{job['name']}@{job['version']}", "variant": job["variant"],
            "success_pct": f["success_pct"], "smooth_success_pct": f["smooth_success_pct"],
            "trials": f["trials"], "wilson95_pct": f["wilson95_pct"],
            "mean_final_target_posterior": f["mean_final_target_posterior"],
            "selected": fields["training"].get("selected"), "recipe": done["recipe"],
            "selection": done["selection"],
            "train_seconds": round(done["train_seconds"], 1)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", required=True)
    p.add_argument("--algo", required=True, choices=("lts", "diayn"))
    p.add_argument("--versions", default="all")
    p.add_argument("--variants", default="plain,residual")
    p.add_argument("--steps", type=positive_int, default=20_000)
    p.add_argument("--trials", type=positive_int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=positive_int, default=2)
    p.add_argument("--library", type=Path, default=PRETRAINED_ROOT)
    args = p.parse_args(argv)
    from skilllib.parallel import run_chunks

    lib = existing_library(args.library, read_only=True)
    name = f"{args.env}/{args.algo}"
    present = lib.versions(name)
    versions = present if args.versions == "all" else [
        int(v) for v in args.versions.split(",") if v.strip()]
    if not present or set(versions) - set(present):
        raise UsageError(f"--versions {args.versions!r}: {name} has versions {present}")
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    bad = [v for v in variants if v not in VARIANTS]
    if bad or not variants:
        raise UsageError(f"--variants {args.variants!r}: unknown {bad}; known: "
                         f"{', '.join(VARIANTS)}")
    with tempfile.TemporaryDirectory() as scratch:
        jobs = [{"library": str(lib.root), "name": name, "version": v, "algo": args.algo,
                 "variant": variant, "steps": args.steps, "seed": args.seed,
                 "trials": args.trials, "out": str(Path(scratch) / f"v{v}-{variant}")}
                for v in versions for variant in variants]
        rows = run_chunks(_one, jobs, workers=args.jobs, progress="masters")
    for row in rows:
        print(json.dumps(row, sort_keys=True), flush=True)
    pooled = {}
    for variant in variants:
        mine = [r for r in rows if r["variant"] == variant]
        trials = sum(r["trials"] for r in mine)
        pooled[variant] = {
            "success_pct": sum(r["success_pct"] * r["trials"] for r in mine) / trials,
            "smooth_success_pct": sum(r["smooth_success_pct"] * r["trials"] for r in mine)
            / trials, "trials": trials}
    print(json.dumps({"pooled": pooled, "skills": name, "versions": versions,
                      "steps": args.steps}, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(report_errors(main))
