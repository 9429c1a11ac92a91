"""Tabulate the figures in every shipped manifest: one markdown row per library version.

    python bench/shipped_table.py [--library PATH] [--rejudge] [--curves ENV --png PNG]

Skill rows: seed, env steps, wall seconds, held-out primitive accuracy, judge purity, diversity,
transition calibration and largest jump (the means over pairs), the pairs that meet both
smoothness bars by themselves (manifests that hold ``transition_pairs``), static primitives and
the shipping bar's misses
(accuracy >= 0.95, purity >= 0.9, no static primitive, HalfCheetah moving, LTS calibration
<= 0.1 and jump <= 0.2). Master rows: the held-out Table 1 success beside smooth's, final target
posterior and training seconds. Reads manifests only (no rollouts), except with ``--rejudge``:
then every skill version judged by an older judge protocol than today's
(``evaluation.judge.JUDGE_PROTOCOL``) has its reference purity measured again with today's
judge (the same references as ``skilllib ship``), shown beside the manifest's and used for the
misses; and every skill version whose static primitives were decided by an older rule (the
episodes pooled: ``static_rule`` absent) has them decided again by today's
(``evaluation.library_quality.STATIC_RULE``, within each episode) on the same references;
and where the judge's features depart from the paper's (``EnvInfo.paper_feature_dims``:
CartPole's pole angle alone), every version's purity under the paper's features is measured
too and shown beside (``paper features: P``; the misses use today's).
With ``--curves ENV`` also draws the learning curves of that env's masters to ``--png``.
"""

from __future__ import annotations

import argparse
import sys

from evaluation.judge import JUDGE_PROTOCOL
from evaluation.library_quality import STATIC_RULE
from evaluation.shipping_bar import skill_misses, smooth_pairs
from skilllib import PRETRAINED_ROOT, SkillLibrary
from skilllib.cli.usage import report_errors


def _measured_now(lib: SkillLibrary, name: str, version: int,
                  feature_dims: tuple[int, ...] | None = None) -> tuple[float, list[int]]:
    """The reference purity and static primitives of a skill version under today's judge and
    static rule, on the references ``skilllib ship`` draws (on ``feature_dims`` if given, else
    the env's judge features)."""
    from evaluation.library_quality import reference_purity, static_primitives
    from evaluation.transition import TrialConfig, reference_segments

    skills = lib.load(name, version)
    refs = reference_segments(skills, TrialConfig(reference_episodes=20,
                                                  feature_dims=feature_dims))
    return (reference_purity(refs, skills.num_skills),
            static_primitives(refs["episode_feature_std"]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--library", default=str(PRETRAINED_ROOT))
    parser.add_argument("--curves", metavar="ENV", help="draw this env's master curves")
    parser.add_argument("--png", default="docs/master_curves.png")
    parser.add_argument("--rejudge", action="store_true",
                        help="measure the purity of older-protocol versions with today's judge")
    args = parser.parse_args()
    lib = SkillLibrary(args.library, read_only=True)
    if args.curves:
        from pathlib import Path

        from evaluation.plots import master_curves

        masters = {f"{n}@{v}": lib.manifest(n, v) for n in lib.names()
                   if n.startswith(f"{args.curves}/") and n.endswith("-master")
                   for v in lib.versions(n) if "curve" in lib.manifest(n, v)["training"]}
        master_curves(masters, Path(args.png))
    print("| library | seed | env steps | wall s | held-out acc | judge purity (protocol) | "
          "between / within var | calibration | largest jump | smooth pairs | misses |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    masters = []
    for name in lib.names():
        if name.endswith("-master"):
            if "downstream" not in lib.manifest(name, lib.versions(name)[-1]):
                masters.append(name)  # a Table 1 master (downstream ones: docs/downstream/)
            continue
        env, algorithm = name.split("/")
        for version in lib.versions(name):
            manifest = lib.manifest(name, version)
            m = manifest["metrics"]
            if "judge_purity" not in m:
                print(f"| {name}@{version} | {manifest['training']['seed']} | "
                      f"{manifest['training']['steps']} | | | | | | | | not shipped by "
                      f"`skilllib ship` (no figures) |")
                continue
            protocol = m.get("judge_protocol", 1)
            purity, static, shown = None, None, f"{m['judge_purity']:.3f} ({protocol})"
            old_protocol = protocol < JUDGE_PROTOCOL
            old_rule = m.get("static_rule") != STATIC_RULE
            if args.rejudge and (old_protocol or old_rule):
                measured_purity, measured_static = _measured_now(lib, name, version)
                if old_protocol:
                    purity = measured_purity
                    shown += f" → {purity:.3f} ({JUDGE_PROTOCOL})"
                if old_rule:
                    static = measured_static
            paper_dims = manifest["env"]["spec"]["paper_feature_dims"]
            if args.rejudge and paper_dims is not None:
                shown += f"; paper features: {_measured_now(lib, name, version, paper_dims)[0]:.3f}"
            misses = skill_misses(env, algorithm, m, purity, static)
            print(f"| {name}@{version} | {manifest['training']['seed']} | {m['env_steps']} | "
                  f"{m['wall_seconds']:.0f} | {m['heldout_primitive_accuracy']:.3f} | "
                  f"{shown} | {m['between_skill_variance']:.3g} / "
                  f"{m['within_skill_variance']:.3g} | {m['transition_calibration_error']:.3f} "
                  f"| {m['transition_largest_jump']:.3f} | {smooth_pairs(m)} | "
                  f"{', '.join(misses) or '-'} |")
    print()
    print("| masters pooled over seeds | trials | master % | smooth % | master - smooth | "
          "libraries below the purity bar |")
    print("|---|---|---|---|---|---|")
    for name in masters:
        rows = [lib.manifest(name, v) for v in lib.versions(name)]
        rows = [r for r in rows if "success_pct" in r["metrics"]]
        if not rows:
            continue
        trials = sum(r["metrics"]["trials"] for r in rows)
        master = sum(r["metrics"]["success_pct"] * r["metrics"]["trials"] for r in rows) / trials
        smooth = sum(r["metrics"]["smooth_success_pct"] * r["metrics"]["trials"]
                     for r in rows) / trials
        low = sum(r["metrics"]["judge_purity"] < 0.9 for r in rows)
        print(f"| {name} ({len(rows)} seeds) | {trials} | {master:.1f} | {smooth:.1f} | "
              f"{master - smooth:+.1f} | {low} of {len(rows)} |")
    print()
    print("| master | skills | mode | decisions | train s | success % (held-out) | smooth % | "
          "master - smooth | final target posterior |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in masters:
        for version in lib.versions(name):
            manifest = lib.manifest(name, version)
            m = manifest["metrics"]
            skills = f"{manifest['skills']['name']}@{manifest['skills']['version']}"
            if "success_pct" not in m:
                print(f"| {name}@{version} | {skills} | {manifest['mode']} | "
                      f"{manifest['training']['steps']} | | | | | no figures |")
                continue
            print(f"| {name}@{version} | {skills} | {manifest['mode']} | "
                  f"{manifest['training']['steps']} | {m['train_seconds']:.0f} | "
                  f"{m['success_pct']:.1f} | {m['smooth_success_pct']:.1f} | "
                  f"{m['success_pct'] - m['smooth_success_pct']:+.1f} | "
                  f"{m['mean_final_target_posterior']:.3f} |")


if __name__ == "__main__":
    sys.exit(report_errors(main))
