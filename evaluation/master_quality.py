"""The evaluation figures every shipped master carries in its manifest.

A master is measured under the Table 1 protocol and judge on held-out trial seeds (disjoint
from Table 1's, from its training pool's and from its training evaluations'): its success rate
with the Wilson 95% interval, per ordered pair, and its mean final target posterior; the smooth
controller of the same mode runs the same trials beside it, so the manifest holds the margin the
master must keep (master >= smooth - 5 points).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from evaluation.evaluate import judged_cells
from evaluation.judge import JUDGE_PROTOCOL
from evaluation.transition import TrialConfig, make_chunks, reference_segments, run_trial_chunk
from skilllib.store import SkillLibrary

__all__ = ["HELDOUT_SEED", "VALIDATION_SEED", "master_figures"]

HELDOUT_SEED = 3_000_000  # Table 1 trials use seeds below 1.3 million
VALIDATION_SEED = 5_000_000  # the trials ``meta ship --recipe select`` chooses on


def master_figures(library_root: str | Path, skills_ref: tuple[str, int], algorithm: str,
                   master_folder: str | Path, n_trials: int = 20,
                   config: TrialConfig | None = None, seed: int = HELDOUT_SEED,
                   controllers: tuple[str, ...] = ("smooth", "master"),
                   references: dict | None = None) -> dict[str, Any]:
    """Judge the master exported in ``master_folder`` (and, by default, smooth beside it) on
    ``skills_ref``, on the trials of ``seed`` (the held-out ones by default). ``references``:
    :func:`~evaluation.transition.reference_segments` of the same skills under ``config``
    (with ``n_trials`` and ``seed``), where the caller judges several masters on the same
    trials (computed here otherwise)."""
    config = replace(config or TrialConfig(), n_trials=n_trials, seed=seed)
    lib = SkillLibrary(library_root, read_only=True)
    skills = lib.load(*skills_ref)
    chunks = make_chunks(str(library_root), (skills.name, skills.version), algorithm,
                         {"folder": str(master_folder)}, skills.num_skills, config,
                         controllers=controllers)
    records = [r for chunk in chunks for r in run_trial_chunk(chunk)]
    refs = references if references is not None else reference_segments(skills, config)
    label = f"{skills.name}@{skills.version}"
    by_library = {label: {"features": refs["features"].tolist(),
                          "labels": refs["labels"].tolist()}}
    cells, purity = judged_cells(records, by_library, skills.num_skills,
                                 skills.env_spec.key)
    by_controller = {c["controller"]: c for c in cells}
    master, smooth = by_controller["master"], by_controller.get("smooth")
    per_pair = {}
    for r in records:
        if r["controller"] == "master":
            key = f"{r['start']}->{r['target']}"
            per_pair.setdefault(key, []).append(r["success"])
    return {
        "success_pct": master["success_pct"],
        "wilson95_pct": master["wilson95_pct"],
        "trials": master["trials"],
        "per_pair_success_pct": {k: 100.0 * sum(v) / len(v) for k, v in per_pair.items()},
        "mean_final_target_posterior": master["mean_final_target_posterior"],
        "terminated_pct": master["terminated_pct"],
        "smooth_success_pct": None if smooth is None else smooth["success_pct"],
        "smooth_mean_final_target_posterior": None if smooth is None
        else smooth["mean_final_target_posterior"],
        "judge_purity": purity[label],
        "judge_protocol": JUDGE_PROTOCOL,
        "trial_seed": config.seed,
    }
