"""skilllib.quality by hand: made-up discriminators whose answers are known."""

import numpy as np
import pytest

from skilllib.quality import (
    CROSSING_MASS,
    non_crossing,
    pair_figures,
    primitive_accuracy,
    share_metrics,
    transition_quality,
)


def _still(obs, z):
    return np.zeros((len(obs), 1), np.float32)


def test_share_metrics_by_hand():
    rigid = [0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1]  # flat, one jump, flat
    m = share_metrics(rigid)
    # |s_k - k/10| = 0, .1, .2, .3, .4, .5, .4, .3, .2, .1, 0
    assert m["calibration_error"] == pytest.approx(2.5 / 11)
    assert m["largest_jump"] == 1.0 and m["monotone"]
    ideal = share_metrics(np.arange(11) / 10)
    assert ideal["calibration_error"] == pytest.approx(0, abs=1e-12)
    assert ideal["largest_jump"] == pytest.approx(0.1)
    assert not share_metrics([0, 0.5, 0.3, 1])["monotone"]
    with pytest.raises(ValueError, match="shape"):
        share_metrics([0.5])


def test_primitive_accuracy_of_a_discriminator_that_always_says_skill_two():
    def always_two(states):
        log_q = np.full((len(states), 4), np.log(0.1), np.float32)
        log_q[:, 2] = np.log(0.7)
        return log_q

    acc = primitive_accuracy(_still, always_two, "pendulum", 4, episodes=1, horizon=60)
    assert acc["per_skill_accuracy"] == [0.0, 0.0, 1.0, 0.0]
    assert acc["accuracy"] == 0.25


def test_transition_quality_of_an_undecided_discriminator():
    def uniform(states):
        return np.full((len(states), 3), np.log(1 / 3), np.float32)

    out = transition_quality(_still, uniform, "pendulum", 3, K=10, episodes=1, horizon=60)
    assert sorted(out["pairs"]) == ["0-1", "0-2", "1-2"]
    for pair in out["pairs"].values():
        np.testing.assert_allclose(pair["shares"], 0.5, atol=1e-6)
    # |0.5 - k/10| summed over k = 0..10 is 3.0
    assert out["calibration_error"] == pytest.approx(3.0 / 11, abs=1e-6)
    assert out["largest_jump"] == pytest.approx(0.0, abs=1e-6)


def test_pair_figures_find_a_jump_through_a_third_primitive():
    # path 0 -> 1 over K = 4: steps 0, 1 on primitive 0's states, step 2 on primitive 2's (the
    # shares' ratio there is of two small posteriors), steps 3, 4 on primitive 1's
    def q(p0, p1):
        return np.array([[p0, p1, 1 - p0 - p1]] * 5)

    found = pair_figures([q(0.9, 0.1), q(0.8, 0.2), q(0.02, 0.08), q(0.2, 0.8), q(0.1, 0.9)],
                         0, 1)
    np.testing.assert_allclose(found["shares"], [0.1, 0.2, 0.8, 0.8, 0.9])
    np.testing.assert_allclose(found["other_mass"], [0, 0, 0.9, 0, 0], atol=1e-12)
    assert found["largest_jump"] == pytest.approx(0.6)
    assert found["largest_jump_step"] == 1 and found["crossing"]
    # the same jump between the pair's own posteriors is no crossing
    direct = pair_figures([q(0.9, 0.1), q(0.8, 0.2), q(0.2, 0.8), q(0.2, 0.8), q(0.1, 0.9)],
                          0, 1)
    assert direct["largest_jump_step"] == 1 and not direct["crossing"]
    assert max(direct["other_mass"]) < CROSSING_MASS


def test_non_crossing_averages_only_the_pairs_that_cross_no_third_primitive():
    pairs = {"0-1": {"calibration_error": 0.1, "largest_jump": 0.2, "crossing": False},
             "0-2": {"calibration_error": 0.5, "largest_jump": 0.9, "crossing": True},
             "1-2": {"calibration_error": 0.3, "largest_jump": 0.4, "crossing": False}}
    found = non_crossing(pairs)
    assert found["pairs"] == 2
    assert found["calibration_error"] == pytest.approx(0.2)
    assert found["largest_jump"] == pytest.approx(0.3)
    every_one_crosses = {k: {**v, "crossing": True} for k, v in pairs.items()}
    assert non_crossing(every_one_crosses) == {"pairs": 0, "calibration_error": None,
                                               "largest_jump": None}
