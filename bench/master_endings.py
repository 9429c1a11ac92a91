"""Which judged sub-window of a master's endings the judge calls no skill.

    python bench/master_endings.py halfcheetah/diayn@16            # its master, shipped library
    python bench/master_endings.py halfcheetah/diayn@16 --lead 50  # target primitive 50 steps early

Runs the master shipped for a skill version (and the smooth controller beside it) on the held-out
trials of its manifest (``evaluation.master_quality``: the same trial code, seeds and judge),
``--trials`` per ordered pair, and prints one JSON line: each controller's success % and the
share of trials whose first, second, ... sub-window is labelled no skill. A master trained with
``arrive`` runs the target primitive itself from the ending window on; ``--lead STEPS`` starts
it that many steps before the window instead (a diagnostic of how long the target primitive takes
to settle from where the master leaves it, never Table 1's protocol).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace

import numpy as np

from evaluation import transition
from evaluation.evaluate import _master_version, judge_records
from evaluation.master_quality import HELDOUT_SEED
from evaluation.transition import TrialConfig, make_chunks, reference_segments, run_trial_chunk
from meta.tasks import TransitionTask
from skilllib import PRETRAINED_ROOT, SkillLibrary
from skilllib.cli.usage import report_errors
from skilllib.store import parse_reference


def _with_lead(lead: int) -> type[TransitionTask]:
    class LeadTransition(TransitionTask):
        def in_window(self, step, horizon):
            return step >= horizon - self.window - lead
    return LeadTransition


def endings(root: str, skills_ref: str, trials: int, lead: int) -> dict:
    lib = SkillLibrary(root, read_only=True)
    skills = lib.load(*parse_reference(skills_ref))
    algorithm = skills.manifest["algorithm"]
    name = f"{skills.name}-master"
    version = _master_version(lib, name, None, skills)  # the latest trained on this version
    if version is None:
        raise ValueError(f"no version of {name} was trained on {skills.label}")
    master = (name, version)
    config = replace(TrialConfig(), n_trials=trials, seed=HELDOUT_SEED)
    chunks = make_chunks(root, (skills.name, skills.version), algorithm, master,
                         skills.num_skills, config, controllers=("smooth", "master"))
    plain = transition.TransitionTask
    transition.TransitionTask = _with_lead(lead) if lead else plain
    try:
        records = [r for chunk in chunks for r in run_trial_chunk(chunk)]
    finally:
        transition.TransitionTask = plain
    refs = reference_segments(skills, config)
    judge_records(records, {skills.label: {"features": refs["features"].tolist(),
                                           "labels": refs["labels"].tolist()}},
                  skills.num_skills)
    out = {"skills": skills.label, "meta": f"{master[0]}@{master[1]}", "lead": lead,
           "trials_per_pair": trials}
    for controller in ("master", "smooth"):
        mine = [r for r in records if r["controller"] == controller]
        # (complete trials, sub-windows); a trial that terminated early has no sub-windows
        labels = np.array([r["labels"] for r in mine if r["complete"]])
        out[controller] = {
            "trials": len(mine),
            "terminated_pct": round(100.0 * np.mean([not r["complete"] for r in mine]), 1),
            "success_pct": round(100.0 * np.mean([r["success"] for r in mine]), 1),
            "no_skill_pct_per_sub_window": np.round(100.0 * (labels == -1).mean(axis=0),
                                                    1).tolist(),
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("skills", help="NAME@VERSION of a skill version with a shipped master")
    parser.add_argument("--library", default=str(PRETRAINED_ROOT))
    parser.add_argument("--trials", type=int, default=6, help="trials per ordered pair")
    parser.add_argument("--lead", type=int, default=0,
                        help="base steps before the ending window the target primitive starts")
    args = parser.parse_args()
    if args.trials <= 0 or args.lead < 0:
        parser.error(f"--trials must be > 0 and --lead >= 0, got {args.trials}, {args.lead}")
    print(json.dumps(endings(args.library, args.skills, args.trials, args.lead)))


if __name__ == "__main__":
    sys.exit(report_errors(main))
