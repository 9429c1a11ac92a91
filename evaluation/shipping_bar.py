"""The shipping bar: what a skill library version must show to count as a good library.

Every skill version published by ``skilllib ship`` records the figures this reads in its
manifest (:mod:`evaluation.library_quality`). The bar, for every version:

- held-out primitive accuracy >= 0.95 (the discriminator tells the primitives apart on
  episodes it never trained on);
- judge purity >= 0.9 (the Table 1 judge tells them apart too, so their cells are reliable);
- no static primitive (every primitive's feature moves within an episode);
- HalfCheetah: every primitive moves (forward-velocity std > 0.1) and their mean velocities
  spread over >= 1 m/s;
- LTS only (and its variants, e.g. ``lts-spread``): transition calibration error <= 0.1 and
  largest jump <= 0.2, the means over the ordered pairs of primitives (:mod:`skilllib.quality`);
  the same figures over the pairs whose path crosses no third primitive's states are recorded
  beside them (``non_crossing``).
"""

from __future__ import annotations

__all__ = ["CALIBRATION_BAR", "JUMP_BAR", "skill_misses", "smooth_pairs"]

CALIBRATION_BAR, JUMP_BAR = 0.1, 0.2  # LTS's smoothness bars, per library or pair




def skill_misses(env: str, algorithm: str, m: dict, purity: float | None = None,
                 static: list[int] | None = None) -> list[str]:
    """The shipping bar's misses of one skill manifest's metrics (``purity`` and ``static``
    override the manifest's judge purity and static primitives); ``algorithm`` is a recipe
    key (``lts``, ``diayn`` or a variant such as ``lts-spread``: ALGORITHM-VARIANT)."""
    misses = []
    if m["heldout_primitive_accuracy"] < 0.95:
        misses.append("accuracy")
    if (m["judge_purity"] if purity is None else purity) < 0.9:
        misses.append("purity")
    static = m["static_primitives"] if static is None else static
    if static:
        misses.append(f"static {static}")
    if env == "halfcheetah":
        features = m["primitive_features"]
        velocity = [f["mean"][0] for f in features]
        if min(f["std"][0] for f in features) <= 0.1:
            misses.append("a primitive does not move")
        if max(velocity) - min(velocity) < 1.0:
            misses.append("x-velocities spread < 1 m/s")
    if algorithm.split("-", 1)[0] == "lts":
        if m["transition_calibration_error"] > CALIBRATION_BAR:
            misses.append("calibration")
        if m["transition_largest_jump"] > JUMP_BAR:
            misses.append("jump")
    return misses


def smooth_pairs(m: dict) -> str:
    """"k of n": the pairs whose own calibration error and largest jump meet the LTS bars
    (``transition_pairs``; "-" for a manifest without them)."""
    pairs = m.get("transition_pairs")
    if not pairs:
        return "-"
    ok = sum(p["calibration_error"] <= CALIBRATION_BAR and p["largest_jump"] <= JUMP_BAR
             for p in pairs.values())
    return f"{ok} of {len(pairs)}"
