"""Where a library's transitions jump: the posterior shares along every pair's path.

    python bench/transition_pairs.py pendulum/lts              # every version, shipped library
    python bench/transition_pairs.py pendulum/lts@8 halfcheetah/lts --library libs

One JSON line per version: for each unordered pair i-j the shares s_0..s_K of
``skilllib.quality.transition_quality`` (the same rollouts as the manifest's calibration error
and largest jump, which are their means over pairs), each pair's calibration error and largest
jump, the posterior mass on neither primitive of the pair at each step (``other``) and whether
the largest jump is where the path runs through a third primitive's states (``crossing``), and
each primitive's mean judge features over the manifest's references (which primitive spins,
parks or runs). ``jumps_over_bar`` counts the pairs whose largest jump is over LTS's bar
(0.2) and how many of those are crossings; ``non_crossing`` is the mean calibration error and
largest jump over the pairs whose largest jump is no crossing (``skilllib.quality.non_crossing``:
how smooth the transitions are where a path need not run through another primitive). Reads the
ONNX library only.
"""

from __future__ import annotations

import argparse
import json
import sys

from evaluation.library_quality import episode_horizon
from evaluation.shipping_bar import JUMP_BAR  # LTS's largest-jump bar, defined once
from skilllib import PRETRAINED_ROOT, SkillLibrary
from skilllib.cli.usage import report_errors
from skilllib.quality import non_crossing, transition_quality


def pairs_of(skills) -> dict:
    """The per-pair shares and figures of one SkillSet, JSON-ready."""
    env, n = skills.env_spec, skills.num_skills
    found = transition_quality(skills.act, skills.discriminate, env, n,
                               horizon=episode_horizon(skills))
    dims = list(skills.manifest["feature_dims"])
    pairs = list(found["pairs"].values())
    return {
        "library": f"{skills.name}@{skills.version}",
        "calibration_error": round(found["calibration_error"], 4),
        "largest_jump": round(found["largest_jump"], 4),
        "feature_names": skills.manifest.get("feature_names", [f"obs[{d}]" for d in dims]),
        "primitive_feature_means": [p["mean"] for p in
                                    skills.manifest["metrics"].get("primitive_features", [])],
        "jumps_over_bar": {"pairs": sum(v["largest_jump"] > JUMP_BAR for v in pairs),
                           "at_crossing": sum(v["largest_jump"] > JUMP_BAR and v["crossing"]
                                              for v in pairs)},
        "non_crossing": {key: round(value, 4) if isinstance(value, float) else value
                         for key, value in non_crossing(found["pairs"]).items()},
        "pairs": {pair: {"shares": [round(x, 3) for x in v["shares"]],
                         "other": [round(x, 3) for x in v["other_mass"]],
                         "calibration_error": round(v["calibration_error"], 4),
                         "largest_jump": round(v["largest_jump"], 4),
                         "largest_jump_step": v["largest_jump_step"],
                         "crossing": v["crossing"]}
                  for pair, v in found["pairs"].items()},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("entries", nargs="+", metavar="entry",
                        help="NAME (every version) or NAME@VERSION")
    parser.add_argument("--library", default=str(PRETRAINED_ROOT))
    args = parser.parse_args()
    lib = SkillLibrary(args.library, read_only=True)
    chosen = []
    for entry in args.entries:
        name, _, version = entry.partition("@")
        versions = [lib.resolve(name, version)] if version else lib.versions(name)
        if not versions:
            parser.error(f"library {args.library} has no versions of {name!r}")
        chosen += [(name, number) for number in versions]
    for name, number in chosen:
        print(json.dumps(pairs_of(lib.load(name, number))), flush=True)


if __name__ == "__main__":
    sys.exit(report_errors(main))
