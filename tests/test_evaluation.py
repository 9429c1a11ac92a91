import importlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from evaluation import SpectralJudge, diversity, evaluate, render, wilson_interval, write_report
from evaluation.evaluate import PURITY_FLOOR, judge_records, summarise_cells
from evaluation.judge import NO_SKILL, TooFewReferences, TransductiveJudge, make_judge
from evaluation.segments import ending_segment, segment_features, windows
from evaluation.transition import TrialConfig, make_chunks, run_trial_chunk
from skilllib.cli import main
from skilllib.parallel import run_chunks

CENTRES = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [10.0, 10.0]])


def _blobs(rng, counts, spread=0.5):
    return np.concatenate([CENTRES[i] + spread * rng.normal(size=(n, 2))
                           for i, n in enumerate(counts)])


def _fitted(seed=0, per_skill=60):
    rng = np.random.default_rng(seed)
    refs, labels = _blobs(rng, [per_skill] * 4), np.repeat(np.arange(4), per_skill)
    return SpectralJudge(4, random_state=0).fit(refs, labels), rng


def test_inductive_judge_fixes_purity_from_references_and_labels_blobs():
    judge, rng = _fitted()
    assert judge.purity == 1.0
    # segments at a reference centre get that skill; a blob between the skills, farther from
    # every reference than the references lie from each other, is no skill
    segments = np.concatenate([CENTRES[2] + 0.5 * rng.normal(size=(30, 2)),
                               CENTRES[1] + 0.5 * rng.normal(size=(10, 2)),
                               np.array([5.0, 5.0]) + 0.3 * rng.normal(size=(30, 2))])
    labels_out = judge.label(segments)
    np.testing.assert_array_equal(labels_out, [2] * 30 + [1] * 10 + [NO_SKILL] * 30)
    assert judge.purity == 1.0  # labelling never moves it


def test_inductive_judge_rejects_a_far_away_blob_and_an_undecided_one():
    judge, rng = _fitted()
    far = np.array([40.0, -30.0]) + 0.5 * rng.normal(size=(25, 2))
    assert np.all(judge.label(far) == NO_SKILL)
    # halfway between two skills' references: no clear majority of votes, or too far
    assert np.all(judge.label(np.array([[5.0, 0.0], [0.0, 5.0]])) == NO_SKILL)


def test_one_segment_labelled_alone_equals_it_labelled_among_many():
    judge, rng = _fitted()
    many = np.concatenate([_blobs(rng, [250] * 4, spread=1.5),
                           rng.uniform(-5, 15, size=(1000, 2))])
    together = judge.label(many)
    alone = np.array([judge.label(x[None])[0] for x in many[::37]])
    np.testing.assert_array_equal(alone, together[::37])
    assert {-1, 0, 1, 2, 3} == set(together.tolist())


def test_transductive_judge_is_kept_as_the_ablation():
    rng = np.random.default_rng(0)
    refs, labels = _blobs(rng, [60] * 4), np.repeat(np.arange(4), 60)
    judge = TransductiveJudge(4, random_state=0).fit(refs, labels)
    assert judge.purity == 1.0
    segments = np.concatenate([CENTRES[2] + 0.5 * rng.normal(size=(30, 2)),
                               np.array([5.0, 5.0]) + 0.3 * rng.normal(size=(30, 2))])
    out = judge.label(segments)
    assert np.all(out[:30] == 2) and np.all(out[30:] == NO_SKILL)


def test_judge_overlapping_references_have_low_purity_and_are_flagged():
    rng = np.random.default_rng(1)
    refs = rng.normal(size=(240, 2))  # four skills that all look the same
    labels = np.repeat(np.arange(4), 60)
    judge = SpectralJudge(4).fit(refs, labels)
    assert judge.purity < PURITY_FLOOR
    records = [_record("pendulum/lts@1", 1, [1, 1])]
    (cell,) = summarise_cells(records, {"pendulum/lts@1": judge.purity}, "pendulum")
    assert cell["unreliable"] and cell["success_pct"] == 100.0 and cell["paper_pct"] == 100


def _record(library, target, labels, complete=True, algorithm="lts", controller="smooth"):
    return {"algorithm": algorithm, "controller": controller, "library": library,
            "target": target, "labels": labels, "complete": complete,
            "success": complete and all(x == target for x in labels),
            "final_posterior": [0.25] * 4}


def test_success_needs_every_sub_window_on_target_and_an_unterminated_episode():
    judge, _rng = _fitted()
    refs = {"lib@1": {"features": judge.references_.tolist(),
                      "labels": judge.reference_labels_.tolist()}}
    at = {s: (CENTRES[s] + 0.1).tolist() for s in range(4)}
    records = [
        {"library": "lib@1", "target": 2, "complete": True, "features": [at[2], at[2]]},
        {"library": "lib@1", "target": 2, "complete": True, "features": [at[2], at[3]]},
        {"library": "lib@1", "target": 2, "complete": True, "features": [at[1], at[2]]},
        {"library": "lib@1", "target": 2, "complete": False, "features": None},
    ]
    purity = judge_records(records, refs, 4)
    assert purity == {"lib@1": 1.0}
    assert [r["labels"] for r in records] == [[2, 2], [2, 3], [1, 2], []]
    assert [r["success"] for r in records] == [True, False, False, False]


def test_pooled_seed_cell_arithmetic_by_hand():
    records = ([_record("p/lts@1", 1, [1, 1])] * 3 + [_record("p/lts@1", 1, [1, -1])]
               + [_record("p/lts@2", 1, [1, 1])] + [_record("p/lts@2", 1, [0, 0])] * 2
               + [_record("p/lts@2", 1, [], complete=False)])
    (cell,) = summarise_cells(records, {"p/lts@1": 0.95, "p/lts@2": 0.85}, "pendulum")
    assert cell["trials"] == 8 and cell["successes"] == 4 and cell["success_pct"] == 50.0
    assert cell["per_library_pct"] == {"p/lts@1": 75.0, "p/lts@2": 25.0}
    assert cell["per_library_range_pct"] == [25.0, 75.0]
    assert cell["wilson95_pct"] == pytest.approx([100 * x for x in wilson_interval(4, 8)])
    assert cell["judge_purity"] == {"p/lts@1": 0.95, "p/lts@2": 0.85} and cell["unreliable"]
    # 14 judged sub-windows, one of them "no skill"; one trial of eight terminated
    assert cell["no_skill_pct"] == pytest.approx(100 / 14)
    assert cell["terminated_pct"] == 12.5


def test_judge_bad_input():
    with pytest.raises(TooFewReferences, match="more than 5 references"):
        SpectralJudge(4).fit(np.zeros((5, 2)), np.array([0, 1, 2, 3, 0]))
    with pytest.raises(ValueError, match=r"labels must lie in 0\.\.3"):
        SpectralJudge(4).fit(np.zeros((6, 2)), np.array([0, 1, 4, 0, 1, 2]))
    with pytest.raises(RuntimeError):
        SpectralJudge(4).label(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="vote_share"):
        SpectralJudge(4, vote_share=0.4)
    with pytest.raises(ValueError, match="unknown judge 'magic'"):
        make_judge("magic", 4)


def test_a_library_with_too_few_references_fails_every_trial():
    refs = {"lib@1": {"features": [[0.0, 0.0]] * 3, "labels": [0, 1, 2]}}
    records = [{"library": "lib@1", "target": 1, "complete": True, "features": [[0, 0], [0, 0]]}]
    assert judge_records(records, refs, 4) == {"lib@1": 0.0}
    assert records[0]["labels"] == [NO_SKILL, NO_SKILL] and not records[0]["success"]


def test_a_skill_without_references_is_never_named():
    rng = np.random.default_rng(0)
    refs, labels = _blobs(rng, [60, 60, 60, 0]), np.repeat(np.arange(3), 60)
    judge = SpectralJudge(4).fit(refs, labels)
    assert judge.missing_skills == [3]
    assert np.all(judge.label(CENTRES[3] + 0.1 * rng.normal(size=(10, 2))) == NO_SKILL)


@pytest.mark.parametrize("k, n, low, high", [(0, 10, 0.0, 0.27753), (5, 10, 0.23659, 0.76341),
                                             (10, 10, 0.72247, 1.0), (1, 100, 0.00177, 0.05449)])
def test_wilson_interval_worked_values(k, n, low, high):
    got = wilson_interval(k, n)
    assert got == pytest.approx((low, high), abs=1e-5)


def test_wilson_bad_input():
    with pytest.raises(ValueError):
        wilson_interval(3, 0)
    with pytest.raises(ValueError):
        wilson_interval(4, 3)


def test_diversity_by_hand():
    result = diversity([np.array([[1.0], [3.0]]), np.array([[5.0], [5.0]])])
    assert result["between_skill_variance"] == pytest.approx(2.25)  # var of (2, 5)
    assert result["within_skill_variance"] == pytest.approx(0.5)  # mean of (1, 0)


def test_segment_features_and_windows():
    trajectory = np.arange(20, dtype=np.float64).reshape(10, 2)
    np.testing.assert_allclose(segment_features(trajectory[-4:], [1]), [16.0, np.std([13, 15, 17, 19])])
    assert windows(trajectory, 3).shape == (3, 3, 2)
    np.testing.assert_array_equal(ending_segment(trajectory, 4), trajectory[6:])
    with pytest.raises(ValueError):
        ending_segment(trajectory, 0)
    with pytest.raises(ValueError):
        segment_features(trajectory, [5])


TINY = TrialConfig(n_trials=2, warmup=20, horizon=60, window=20, hold=10, reference_episodes=2)


@pytest.fixture(scope="module")
def two_libraries(published, trained):
    lib, _skills = published
    _, exported = trained("pendulum", "diayn")
    if not lib.versions("pendulum/diayn"):
        lib.publish(exported, "pendulum/diayn")
    return lib


@pytest.mark.slow
def test_serial_and_process_executors_give_identical_reports(two_libraries):
    lib = two_libraries
    refs = {"lts": ("pendulum/lts", 1), "diayn": ("pendulum/diayn", 1)}
    serial = evaluate(str(lib.root), refs, config=TINY, executor="serial", curve_pairs=1)
    process = evaluate(str(lib.root), refs, config=TINY, executor="process", workers=2,
                       curve_pairs=1)
    assert serial["records"] == process["records"]
    assert serial["cells"] == process["cells"]
    assert len(serial["records"]) == 2 * 2 * 12 * 2  # libraries x cells x pairs x trials
    assert {c["controller"] for c in serial["cells"]} == {"random", "smooth"}


@pytest.mark.xdist_group("ray")  # beside the cluster test, whose `ray stop` ends every Ray
def test_ray_executor_matches_serial(two_libraries):
    pytest.importorskip("ray")
    chunks = make_chunks(str(two_libraries.root), ("pendulum/lts", 1), "lts", None, 4, TINY,
                         controllers=("smooth",))[:2]
    assert run_chunks(run_trial_chunk, chunks, "ray", workers=2) == run_chunks(
        run_trial_chunk, chunks, "serial")


@pytest.mark.slow
def test_report_renders_from_json_alone(two_libraries, tmp_path, capsys, monkeypatch):
    # five renders below, each with a t-SNE of the sampled states: a small sample will do
    monkeypatch.setattr(importlib.import_module("evaluation.evaluate"), "TSNE_POINTS_PER_SKILL", 30)
    lib = two_libraries
    report = evaluate(str(lib.root), {"lts": ("pendulum/lts", 1), "diayn": ("pendulum/diayn", 1)},
                      config=TINY, executor="serial", curve_pairs=1)
    out = write_report({"pendulum": report}, tmp_path / "first")
    document = json.loads((out / "report.json").read_text())
    assert document["envs"]["pendulum"]["config"]["n_trials"] == 2
    assert "Table 1" in (out / "report.md").read_text()
    moved = tmp_path / "elsewhere"
    moved.mkdir()
    shutil.copy(out / "report.json", moved / "report.json")
    render(moved / "report.json")
    for name in ("report.md", "pendulum_tsne.png", "pendulum_skills_boxplot.png",
                 "pendulum_transition_curves.png", "pendulum_smooth_transition.png"):
        assert (moved / name).stat().st_size > 0
    assert main(["report", "--from", str(moved / "report.json"), "--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "report.md").read_text() == (moved / "report.md").read_text()
    # judging again from the stored segments and references, with the same seed, agrees
    assert main(["report", "--from", str(moved / "report.json"), "--out", str(tmp_path / "j"),
                 "--rejudge", "0"]) == 0
    rejudged = json.loads((tmp_path / "j" / "report.json").read_text())["envs"]["pendulum"]
    assert rejudged["cells"] == document["envs"]["pendulum"]["cells"]
    assert [r["labels"] for r in rejudged["records"]] == [
        r["labels"] for r in document["envs"]["pendulum"]["records"]]
    assert rejudged["ablation_cells"] == document["envs"]["pendulum"]["ablation_cells"]
    assert (moved / "pendulum_transition_shares.png").stat().st_size > 0
    # the other judge as the report's judge: the ablation becomes the table and back
    assert main(["report", "--from", str(tmp_path / "j" / "report.json"), "--rejudge", "0"]) == 0


def test_evaluation_bad_input(published, tmp_path, tiny):
    from export import export_trainer
    from skilllib.train.trainer import SkillTrainer

    lib, _ = published
    trainer = SkillTrainer(tiny(n_skills=3))
    trainer.train()
    export_trainer(trainer, tmp_path / "three", evaluate=False)
    if not lib.versions("pendulum/three"):
        lib.publish(tmp_path / "three", "pendulum/three")
    with pytest.raises(ValueError, match="N=4 but its baseline pendulum/three@1 has N=3"):
        evaluate(str(lib.root), {"lts": ("pendulum/lts", 1), "diayn": ("pendulum/three", 1)},
                 config=TINY, executor="serial")
    with pytest.raises(ValueError, match="n_trials must be > 0"):
        TrialConfig(n_trials=0)
    with pytest.raises(ValueError, match="window=600 is longer than horizon=500"):
        TrialConfig(window=600)
    assert main(["table1", "--envs", "acrobot", "--out", str(tmp_path / "t")]) == 2
    assert main(["evaluate", "--library", str(lib.root), "--skills", "pendulum/lts",
                 "--baseline", "pendulum/lts", "--trials", "0", "--out", str(tmp_path / "e")]) == 2


def test_references_are_whole_live_windows_and_fallen_trials_fail(published):
    from evaluation.transition import reference_segments
    from skilllib.rollout import rollout_latents

    lib, skills = published
    cartpole = skills["cartpole"]  # barely trained: the pole falls within tens of steps
    config = TrialConfig(n_trials=2, warmup=0, horizon=60, window=20, hold=10,
                         reference_episodes=3)
    refs = reference_segments(cartpole, config)
    rollouts = rollout_latents(cartpole.act, "cartpole", np.eye(4, dtype=np.float32), 3,
                               seed=config.seed + 7_000_000, horizon=60)
    live = rollouts.alive.sum(axis=2)  # (skill, episode) live steps
    expected = [int(sum(n // config.segment for n in live[i])) for i in range(4)]
    assert np.bincount(refs["labels"], minlength=4).tolist() == expected
    # the std of each judge feature within each episode's live steps (warmup 0 here)
    dims = config.dims(cartpole)
    for i in range(4):
        assert refs["episode_feature_std"][i].shape == (3, len(dims))
        for e in range(3):
            lived = rollouts.observations[i, e][rollouts.alive[i, e]][:, dims]
            np.testing.assert_allclose(refs["episode_feature_std"][i][e], lived.std(axis=0),
                                       rtol=1e-6)
    assert refs["features"].shape == (sum(expected), 4)  # mean and std of angle and position
    chunk = make_chunks(str(lib.root), ("cartpole/lts", 1), "lts", None, 4, config,
                        controllers=("smooth",))[0]
    for record in run_trial_chunk(chunk):
        assert record["complete"] == (record["base_steps"] == 60)
        assert (record["features"] is None) == (not record["complete"])


def test_a_primitive_that_holds_still_in_each_episode_is_static_wherever_it_holds():
    from evaluation.library_quality import STATIC_STD, static_primitives

    rng = np.random.default_rng(0)
    # every feature constant within each of five episodes: static, whether it holds at one
    # place or at another in each episode (the within-episode stds do not tell them apart)
    still = np.zeros((5, 2))
    moving = rng.uniform(0.1, 1.0, size=(5, 2))
    mostly_moving = np.concatenate([still[:2], moving[:3]])  # still in 2 episodes of 5
    mostly_still = np.concatenate([still[:3], moving[:2]])
    one_feature_moves = np.column_stack([np.zeros(5), np.full(5, 10 * STATIC_STD)])
    fell = np.full((5, 2), np.nan)  # no episode reached the judged window
    fell_mostly = np.concatenate([np.full((4, 2), np.nan), still[:1]])
    assert static_primitives([still, moving, mostly_moving, mostly_still, one_feature_moves,
                              fell, fell_mostly]) == [0, 3, 6]


def test_static_references_still_name_a_segment_on_them():
    refs = np.repeat(CENTRES, 30, axis=0)  # four static skills: identical references each
    judge = SpectralJudge(4).fit(refs, np.repeat(np.arange(4), 30))
    assert judge.purity >= 0.95  # coinciding points make a degenerate neighbour graph
    np.testing.assert_array_equal(judge.label(CENTRES + 1e-9), [0, 1, 2, 3])
    assert np.all(judge.label(CENTRES + 0.5) == NO_SKILL)


def test_versions_all_pools_every_seed_of_a_library(two_libraries, trained, tmp_path):
    lib = two_libraries
    _, exported = trained("pendulum", "lts")
    if len(lib.versions("pendulum/lts")) < 2:
        lib.publish(exported, "pendulum/lts")
    versions = lib.versions("pendulum/lts")
    report = evaluate(str(lib.root), {"lts": ("pendulum/lts", "all"),
                                      "diayn": ("pendulum/diayn", 1)},
                      config=TINY, executor="serial", curve_pairs=1)
    assert report["libraries"]["lts"]["versions"] == versions
    lts = [c for c in report["cells"] if c["algorithm"] == "lts"]
    for cell in lts:
        assert sorted(cell["per_library_pct"]) == [f"pendulum/lts@{v}" for v in versions]
        assert cell["trials"] == len(versions) * 12 * TINY.n_trials
        assert set(cell["judge_purity"]) == set(cell["per_library_pct"])
    assert set(report["references"]) == {f"pendulum/lts@{v}" for v in versions} | {
        "pendulum/diayn@1"}


@pytest.mark.parametrize("fixture, static", [("pendulum_diayn2_references.npz", [1]),
                                             ("pendulum_lts4_references.npz", [1, 3]),
                                             ("pendulum_diayn2_references_40.npz", [1])])
def test_judge_purity_is_whole_on_real_references_of_shipped_libraries(fixture, static):
    # references of shipped Pendulum libraries (round 3: DIAYN seed 0, LTS seed 2 as table1
    # --quick drew them, rounded as its report stores them) whose static primitives' segments
    # differ by < 1e-4 (episodes settling apart); the k-NN graph those differences draw split
    # such a skill and merged two others (purity 0.85 and 0.87 with the protocol-1 judge, the
    # second with a jitter of 1e-6 too); the third has 40 episodes per primitive, as `table1
    # --versions all` draws them: two outlying episodes of 400 references made a component of
    # their own in the 20-NN graph, took a cluster, and two skills shared one (purity 0.63)
    data = np.load(Path(__file__).parent / "data" / fixture)
    refs, labels = data["features"], data["labels"]
    for skill in static:
        assert np.ptp(refs[labels == skill], axis=0).max() < 1e-4
    judge = SpectralJudge(4).fit(refs, labels)
    assert judge.purity == 1.0
    assert set(judge.cluster_to_skill.tolist()) == {0, 1, 2, 3}


def test_judge_measures_distances_in_units_of_a_skills_own_spread():
    # four skills that hold different places (dim 0, tight) beside a feature that is the same
    # noise for all (dim 1): standardised by its overall std, the noise would weigh as much as
    # the places; in units of the within-skill spread the places separate
    rng = np.random.default_rng(3)
    places = np.repeat([-0.12, -0.04, 0.0, 0.06], 200)
    refs = np.stack([places + 0.003 * rng.normal(size=800), rng.normal(size=800)], axis=1)
    labels = np.repeat(np.arange(4), 200)
    judge = SpectralJudge(4).fit(refs, labels)
    assert judge.purity == 1.0
    np.testing.assert_allclose(judge.scale_, [0.003, 1.0], rtol=0.1)
    assert np.all(judge.label(np.array([[0.03, 0.0]])) == NO_SKILL)  # between two places
