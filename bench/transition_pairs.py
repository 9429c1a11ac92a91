"""Where a library's transitions jump: the posterior shares along every pair's path.

    python bench/transition_pairs.py pendulum/lts              # every version, shipped library
    python bench/transition_pairs.py pendulum/lts@8 --library libs

One JSON line per version: for each unordered pair i-j the shares s_0..s_K of
``skilllib.quality.transition_quality`` (the same rollouts as the manifest's calibration error
and largest jump, which are their means over pairs), each pair's calibration error and largest
jump, and each primitive's mean judge features over the manifest's references (which primitive
spins, parks or runs). Reads the ONNX library only.
"""

from __future__ import annotations

import argparse
import json

from evaluation.library_quality import episode_horizon
from skilllib import PRETRAINED_ROOT, SkillLibrary
from skilllib.quality import transition_quality


def pairs_of(skills) -> dict:
    """The per-pair shares and figures of one SkillSet, JSON-ready."""
    env, n = skills.manifest["env"]["key"], skills.num_skills
    found = transition_quality(skills.act, skills.discriminate, env, n,
                               horizon=episode_horizon(skills))
    dims = list(skills.manifest["feature_dims"])
    return {
        "library": f"{skills.name}@{skills.version}",
        "calibration_error": round(found["calibration_error"], 4),
        "largest_jump": round(found["largest_jump"], 4),
        "feature_names": skills.manifest.get("feature_names", [f"obs[{d}]" for d in dims]),
        "primitive_feature_means": [p["mean"] for p in
                                    skills.manifest["metrics"].get("primitive_features", [])],
        "pairs": {pair: {"shares": [round(x, 3) for x in v["shares"]],
                         "calibration_error": round(v["calibration_error"], 4),
                         "largest_jump": round(v["largest_jump"], 4)}
                  for pair, v in found["pairs"].items()},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("entry", help="NAME (every version) or NAME@VERSION")
    parser.add_argument("--library", default=str(PRETRAINED_ROOT))
    args = parser.parse_args()
    lib = SkillLibrary(args.library, read_only=True)
    name, _, version = args.entry.partition("@")
    versions = [lib.resolve(name, version)] if version else lib.versions(name)
    if not versions:
        parser.error(f"library {args.library} has no versions of {name!r}")
    for number in versions:
        print(json.dumps(pairs_of(lib.load(name, number))), flush=True)


if __name__ == "__main__":
    main()
