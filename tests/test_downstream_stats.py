"""The downstream report's statistics: rliable's estimates, the probability of improvement, the
verdicts (a claim only where intervals separate), the best master chosen on validation."""

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as scipy_stats

from evaluation.downstream_report import expectations
from evaluation.downstream_stats import (
    analyse,
    compare,
    estimates,
    probability_of_improvement,
    verdict,
)


def _binary(rng, shape, p):
    return (rng.random(shape) < p).astype(np.float64)


def test_the_vectorised_probability_of_improvement_is_rliables():
    from rliable import metrics

    rng = np.random.default_rng(0)
    for shape_x, shape_y, p, q in (((5, 20), (5, 20), 0.6, 0.4), ((5, 20), (3, 20), 0.3, 0.3),
                                   ((4, 7), (6, 7), 0.9, 0.1)):
        x, y = _binary(rng, shape_x, p), _binary(rng, shape_y, q)
        assert probability_of_improvement(x, y) == pytest.approx(
            metrics.probability_of_improvement(x, y), abs=1e-12)
    assert probability_of_improvement(np.ones((3, 4)), np.zeros((3, 4))) == 1.0
    assert probability_of_improvement(np.zeros((3, 4)), np.zeros((3, 4))) == 0.5  # ties: half


def test_estimates_are_the_mean_and_iqm_with_reproducible_intervals():
    rng = np.random.default_rng(1)
    scores = {"a": _binary(rng, (5, 20), 0.7), "b": rng.random((5, 20)), "zero": np.zeros((3, 20))}
    found = estimates(scores, seed=3)
    for name, x in scores.items():
        assert found[name]["mean"] == pytest.approx(x.mean())
        assert found[name]["iqm"] == pytest.approx(scipy_stats.trim_mean(x.ravel(), 0.25))
        low, high = found[name]["mean_ci"]
        assert low <= found[name]["mean"] <= high
        assert found[name]["n"] == list(x.shape)
    assert found["zero"]["mean_ci"] == [0.0, 0.0]  # no noise, no width
    assert found["a"]["mean_ci"][1] - found["a"]["mean_ci"][0] > 0.05  # noise, width
    assert estimates(scores, seed=3) == found  # the same seed, the same numbers


def test_a_claim_only_where_the_intervals_separate_and_ties_printed_as_ties():
    rng = np.random.default_rng(2)
    high, low = _binary(rng, (5, 20), 0.9), _binary(rng, (5, 20), 0.1)
    near = _binary(rng, (5, 20), 0.85)
    found = estimates({"high": high, "low": low, "near": near, "flat": np.full((5, 20), 0.16),
                       "flat2": np.full((5, 20), 0.16)})
    assert verdict("high", "low", found, "mean_ci") == "high > low"
    assert verdict("low", "high", found, "mean_ci") == "high > low"
    assert "tie" in verdict("high", "near", found, "mean_ci")
    assert "tie" in verdict("flat", "flat2", found, "mean_ci")  # an exact tie is no win
    poi = compare(high, low)
    assert poi["ci"][0] <= poi["p_improvement"] <= poi["ci"][1] and poi["ci"][0] > 0.5


def _method(success_rows, validation=None):
    rows = np.asarray(success_rows, dtype=np.float64)
    return {"success": rows.mean(axis=1).tolist(), "success_mean": float(rows.mean()),
            "episode_success": rows.tolist(), "validation_success": validation or
            [None] * len(rows), "steps_to_80": [None] * len(rows),
            "curve": {"steps": [1000], "success": [rows.mean(axis=1).tolist()]}}


def test_the_best_master_is_chosen_on_validation_never_on_held_out_episodes():
    rng = np.random.default_rng(4)
    methods = {
        # the better held-out figure, the worse validation: not chosen
        "lts-select": _method(_binary(rng, (3, 10), 0.9), validation=[0.2, 0.3, 0.1]),
        "lts-latent": _method(_binary(rng, (3, 10), 0.5), validation=[0.6, 0.5, 0.7]),
        "lts-oracle": _method(_binary(rng, (3, 10), 0.95)),  # a baseline is never "best"
        "sac": _method(np.zeros((3, 10))),
    }
    found = analyse(methods)
    assert found["best"] == {"lts": "lts-latent"}
    (vs_sac, latent_select, vs_oracle) = found["comparisons"]
    assert vs_sac["methods"] == ["lts-latent", "sac"] and vs_sac["verdict"] == "lts-latent > sac"
    assert latent_select["methods"] == ["lts-latent", "lts-select"]
    assert vs_oracle["methods"] == ["lts-latent", "lts-oracle"]
    for m in methods.values():  # the intervals are written into every row
        assert m["success_interval95"][0] <= m["success_mean"] <= m["success_interval95"][1]
    lines = " ".join(expectations({"tasks": {"t": {"budget_steps": 1000, "methods": methods,
                                                   **found}}}))
    assert "**best-lts better** (the 95 % intervals separate)" in lines
    assert "target best LTS master ≥ its oracle − 0.05: `lts-latent`" in lines and "(missed" in lines


def test_an_exact_tie_at_the_trivial_level_reads_as_a_tie():
    methods = {"lts-select": _method(np.full((3, 10), 0.0), validation=[0.0, 0.0, 0.0]),
               "diayn-select": _method(np.full((3, 10), 0.0), validation=[0.0, 0.0, 0.0]),
               "sac": _method(np.full((3, 10), 0.0))}
    found = analyse(methods)
    lines = expectations({"tasks": {"t": {"budget_steps": 1000, "methods": methods, **found}}})
    ties = [x for x in lines if "P(" in x]
    assert len(ties) == 3 and all("a tie (the 95 % intervals overlap)" in x for x in ties)
    assert not any("met" in x for x in ties)


def test_a_win_over_sac_is_counted_whole_pretraining_included():
    rng = np.random.default_rng(5)
    lts = _method(_binary(rng, (3, 10), 0.6), validation=[0.6, 0.6, 0.6])
    lts["pretrain_steps"] = 3000
    sac = _method(np.zeros((3, 10)))
    sac["pretrain_steps"] = None
    methods = {"lts-select": lts, "sac": sac}
    task = {"budget_steps": 1000, "methods": methods, **analyse(methods)}
    line = [x for x in expectations({"tasks": {"t": task}}) if "counted whole" in x]
    assert line and "SAC from scratch was trained to 1k only" in line[0] and "4k" in line[0]
    sac["curve"] = {"steps": [1000, 4000], "success": [[0.0] * 3, [1.0, 1.0, 0.9]]}
    line = [x for x in expectations({"tasks": {"t": task}}) if "counted whole" in x]
    assert "SAC from scratch at 4k: 0.97 (SAC catches up" in line[0]  # means only, no episodes
    # SAC's held-out episodes at the master's whole cost: a comparison with intervals there
    lts["budget_steps"] = sac["budget_steps"] = 1000
    for episodes, said in ((np.ones((3, 10)), "SAC wins at the same cost"),
                           (np.zeros((3, 10)), "the library still wins"),
                           (_binary(rng, (3, 10), 0.6), "a tie at the same cost")):
        sac["episode_success_past_budget"] = {"steps": [2000, 4000],
                                              "success": [[None] * 3, episodes.tolist()]}
        task = {"budget_steps": 1000, "methods": methods, **analyse(methods)}
        (whole,) = [c for c in task["comparisons"] if c["b"] == "sac@4k"]
        assert whole["methods"] == ["lts-select", "sac"] and whole["b_steps"] == 4000
        assert whole["b_mean"] == float(episodes.mean())
        (line,) = [x for x in expectations({"tasks": {"t": task}}) if "counted whole" in x]
        assert f"SAC from scratch at 4k: {episodes.mean():.2f} [" in line and said in line
    # README's block says it beside the win at the budget (bench/results_page.py)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from results_page import second_edition_lines

    for m in methods.values():
        m.update(wall_seconds=[1.0] * 3, skills=[None] * 3)
    report = {"seeds": [0, 1, 2], "eval_episodes": 10, "created": "2026-12-24",
              "tasks": {"skilllib/T-v1": task}}
    (said,) = [x for x in second_edition_lines(report) if x.startswith("- T-v1")]
    assert "lts above SAC (at the library's whole cost, SAC at 4k: ties)" in said
    # SAC not trained as far as the master's whole cost: no comparison at a cost
    sac["episode_success_past_budget"] = {"steps": [2000], "success": [np.ones((3, 10)).tolist()]}
    assert not [c for c in analyse(methods)["comparisons"] if "b_steps" in c]


def test_a_master_that_earns_its_reward_but_not_the_success_rule_is_told_apart():
    rng = np.random.default_rng(6)
    master = _method(np.zeros((3, 10)), validation=[0.0, 0.0, 0.0])
    oracle = _method(_binary(rng, (3, 10), 0.3))
    master["return"], oracle["return"] = [-1080.0, -1100.0, -1090.0], [-2040.0] * 3
    methods = {"diayn-select": master, "diayn-oracle": oracle}
    task = {"budget_steps": 1000, "methods": methods, **analyse(methods)}
    (line,) = [x for x in expectations({"tasks": {"t": task}}) if "disagree" in x]
    assert "`diayn-select` earns more reward than `diayn-oracle` (return -1090.0 against " \
           "-2040.0)" in line
    master["return"] = [-2100.0] * 3  # less reward and less success: a learner's shortfall
    assert not [x for x in expectations({"tasks": {"t": task}}) if "disagree" in x]


def test_the_halfcheetah_target_is_the_built_in_sparse_tasks_alone():
    rng = np.random.default_rng(7)
    methods = {"lts-select": _method(_binary(rng, (3, 10), 0.85), validation=[0.8, 0.9, 0.8]),
               "sac": _method(_binary(rng, (3, 10), 0.1))}
    found = analyse(methods)
    for task_id, expected in (("skilllib/HalfCheetahVelocityScheduleSparse-v1", 1),
                              ("my_tasks:HalfCheetahSparse-v0", 0)):
        lines = expectations({"tasks": {task_id: {"budget_steps": 1000, "methods": methods,
                                                  **found}}})
        hits = [x for x in lines if "≥ 0.8 and ≥ SAC + 0.3" in x]
        assert len(hits) == expected
        assert all("(met)" in x for x in hits) or methods["lts-select"]["success_mean"] < 0.8
