"""Mean final log q_φ(ω_target | s) of LTS-master and DIAYN-master against random and smooth.

    python bench/meta_quality.py --env pendulum [--steps 20000] [--episodes 5]

Skills come from the shipped pretrained library (``--library`` for another). For each library
a PPO master is trained on transition tasks (start and target drawn per episode) with a fixed
budget of ``--steps`` decisions, published into a temporary library, then every controller
runs every ordered pair for ``--episodes`` seeds (warmup 200, horizon 500, hold 50); the number
reported is the discriminator's log-posterior of the target at the last state. Prints one JSON
line.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from evaluation.transition import TrialConfig, make_chunks, run_trial_chunk
from meta import TransitionTask
from meta.train import train_meta
from skilllib import SkillLibrary, pretrained
from skilllib.cli.usage import report_errors


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="pendulum")
    parser.add_argument("--library", help="library root holding <env>/lts and <env>/diayn")
    parser.add_argument("--steps", type=int, default=20_000, help="PPO decisions per master")
    parser.add_argument("--episodes", type=int, default=5, help="seeds per ordered pair")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    source = SkillLibrary(args.library) if args.library else pretrained()
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        lib = SkillLibrary(Path(tmp) / "lib")
        for alg, mode in (("lts", "latent"), ("diayn", "weights")):
            name = f"{args.env}/{alg}"
            version = source.resolve(name)
            target = Path(tmp) / "lib" / name / str(version)
            shutil.copytree(source.root / name / str(version), target)
            skills = lib.load(name, version)
            start = time.perf_counter()
            train_meta(skills, TransitionTask(), mode=mode, steps=args.steps, seed=args.seed,
                       out_dir=Path(tmp) / f"{alg}-master", n_steps=128, batch_size=256)
            train_s = time.perf_counter() - start
            meta = (f"{name}-master", lib.publish(Path(tmp) / f"{alg}-master", f"{name}-master"))
            config = TrialConfig(n_trials=args.episodes, seed=args.seed)
            chunks = make_chunks(str(lib.root), (name, version), alg, meta,
                                 skills.num_skills, config)
            records = [r for chunk in chunks for r in run_trial_chunk(chunk)]
            row = {"master_train_seconds": round(train_s, 1)}
            for controller in ("random", "smooth", "master"):
                logs = [np.log(max(r["final_posterior"][r["target"]], 1e-12))
                        for r in records if r["controller"] == controller]
                row[f"{controller}_mean_final_log_q_target"] = round(float(np.mean(logs)), 4)
            results[alg] = row
    print(json.dumps({"bench": "meta_quality", "env": args.env, "steps": args.steps,
                      "episodes_per_pair": args.episodes, "results": results}))


if __name__ == "__main__":
    sys.exit(report_errors(main))
