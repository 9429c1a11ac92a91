"""The master's transition reward, measured: ending window vs whole episode, with and without
``arrive``, on one shipped library, same seed and budget, judged under the Table 1 protocol.

    python bench/master_reward.py --skills pendulum/lts@2 [--combos episode:arrive,ending:free]
        [--png docs/master_curves_pendulum.png]

Each combination trains a master (``train_meta``, 20k decisions, seed 0; path mode for an LTS
library, weights for DIAYN) and judges it with ``evaluation.master_quality.master_figures``
(20 held-out trials per ordered pair, the smooth controller on the same trials). One JSON line
per combination; with ``--png``, the runs' learning curves (held-out final target posterior
every 2,000 decisions) in one figure, each labelled with its Table 1 success.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import torch

from evaluation.master_quality import master_figures
from evaluation.plots import master_curves
from meta import TransitionTask
from meta.train import train_meta
from skilllib import PRETRAINED_ROOT, SkillLibrary
from skilllib.cli.usage import report_errors
from skilllib.store import parse_reference

ALL = "ending:arrive,ending:free,episode:arrive,episode:free"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skills", default="pendulum/lts@2")
    parser.add_argument("--library", default=str(PRETRAINED_ROOT))
    parser.add_argument("--combos", default=ALL, help="REWARD:arrive|free, comma separated")
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--png", type=Path, help="draw the runs' learning curves here")
    args = parser.parse_args()
    torch.set_num_threads(1)
    name, version = parse_reference(args.skills)
    lib = SkillLibrary(args.library, read_only=True)
    skills = lib.load(name, version)
    algorithm = name.split("/")[-1]
    mode = "path" if algorithm == "lts" else "weights"
    runs = {}
    for combo in args.combos.split(","):
        reward, ending = combo.split(":")
        with tempfile.TemporaryDirectory() as out:
            began = time.perf_counter()
            result = train_meta(skills, TransitionTask(reward=reward, arrive=ending == "arrive"),
                                mode=mode, steps=args.steps, seed=0, out_dir=out,
                                eval_every=2000, eval_episodes=16)
            seconds = time.perf_counter() - began
            f = master_figures(args.library, (skills.name, skills.version), algorithm, out,
                               n_trials=args.trials)
        label = f"{skills.label}, reward={reward}, {'arrive' if ending == 'arrive' else 'free ending'}"
        runs[label] = {"training": {"curve": result.curve}, "metrics": f}
        print(json.dumps({"bench": "master_reward", "skills": skills.label, "mode": mode,
                          "reward": reward, "arrive": ending == "arrive",
                          "train_seconds": round(seconds, 1),
                          "success_pct": round(f["success_pct"], 1),
                          "smooth_success_pct": round(f["smooth_success_pct"], 1),
                          "mean_final_target_posterior":
                              round(f["mean_final_target_posterior"], 3)}), flush=True)
    if args.png:
        master_curves(runs, args.png)


if __name__ == "__main__":
    sys.exit(report_errors(main))
