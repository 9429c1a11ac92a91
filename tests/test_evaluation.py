import json
import shutil

import numpy as np
import pytest

from evaluation import SpectralJudge, diversity, evaluate, render, wilson_interval, write_report
from evaluation.evaluate import PURITY_FLOOR, summarise_cells
from evaluation.executors import run_chunks
from evaluation.segments import ending_segment, segment_features, windows
from evaluation.transition import TrialConfig, make_chunks, run_trial_chunk
from skilllib.cli import main

CENTRES = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [10.0, 10.0]])


def _blobs(rng, counts, spread=0.5):
    return np.concatenate([CENTRES[i] + spread * rng.normal(size=(n, 2))
                           for i, n in enumerate(counts)])


def test_judge_on_separated_blobs_gives_the_constructed_rate():
    rng = np.random.default_rng(0)
    refs, labels = _blobs(rng, [60] * 4), np.repeat(np.arange(4), 60)
    judge = SpectralJudge(4, random_state=0).fit(refs, labels)
    assert judge.purity == 1.0
    # 30 segments that end at their target (skill 2), 10 at skill 1, and 30 in the middle of
    # nowhere (a group larger than n_neighbors, so it forms the "other" cluster)
    segments = np.concatenate([CENTRES[2] + 0.5 * rng.normal(size=(30, 2)),
                               CENTRES[1] + 0.5 * rng.normal(size=(10, 2)),
                               np.array([5.0, 5.0]) + 0.3 * rng.normal(size=(30, 2))])
    labels_out = judge.label(segments)
    assert np.mean(labels_out == 2) == pytest.approx(30 / 70)
    assert np.all(labels_out[30:40] == 1) and np.all(labels_out[40:] == -1)
    assert judge.purity == 1.0


def test_judge_overlapping_references_have_low_purity_and_are_flagged():
    rng = np.random.default_rng(1)
    refs = rng.normal(size=(240, 2))  # four skills that all look the same
    labels = np.repeat(np.arange(4), 60)
    judge = SpectralJudge(4).fit(refs, labels)
    assert judge.purity < PURITY_FLOOR
    records = [{"algorithm": "lts", "controller": "smooth", "success": True, "target": 1,
                "final_posterior": [0.25] * 4}]
    (cell,) = summarise_cells(records, {"lts": judge.purity}, "pendulum")
    assert cell["unreliable"] and cell["success_pct"] == 100.0 and cell["paper_pct"] == 100


def test_judge_bad_input():
    with pytest.raises(ValueError, match="no references for skills \\[3\\]"):
        SpectralJudge(4).fit(np.zeros((3, 2)), np.array([0, 1, 2]))
    with pytest.raises(RuntimeError):
        SpectralJudge(4).label(np.zeros((2, 2)))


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
    assert ending_segment(trajectory, 50).shape == (10, 2)  # shorter than a window: all of it
    with pytest.raises(ValueError):
        ending_segment(trajectory, 0)
    with pytest.raises(ValueError):
        segment_features(trajectory, [5])


TINY = TrialConfig(n_trials=2, warmup=20, horizon=60, window=20, hold=10, reference_episodes=2)


@pytest.fixture(scope="module")
def two_libraries(published, trained):
    lib, skills = published
    _, exported = trained("pendulum", "diayn")
    if not lib.versions("pendulum/diayn"):
        lib.publish(exported, "pendulum/diayn")
    return lib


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


def test_ray_executor_matches_serial(two_libraries):
    pytest.importorskip("ray")
    chunks = make_chunks(str(two_libraries.root), ("pendulum/lts", 1), "lts", None, 4, TINY,
                         controllers=("smooth",))[:2]
    assert run_chunks(run_trial_chunk, chunks, "ray", workers=2) == run_chunks(
        run_trial_chunk, chunks, "serial")


def test_report_renders_from_json_alone(two_libraries, tmp_path, capsys):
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
    assert [r["label"] for r in rejudged["records"]] == [
        r["label"] for r in document["envs"]["pendulum"]["records"]]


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


def test_table1_quick_runs_from_the_shipped_library(tmp_path):
    from evaluation.table1 import table1

    md = table1(tmp_path / "t1", ["pendulum"], quick=True, executor="serial", trials=1)
    document = json.loads((tmp_path / "t1" / "report.json").read_text())
    report = document["envs"]["pendulum"]
    assert {(c["algorithm"], c["controller"]) for c in report["cells"]} == {
        (a, c) for a in ("lts", "diayn") for c in ("random", "smooth", "master")}
    assert all(c["trials"] == 12 for c in report["cells"])  # 12 ordered pairs x 1 trial
    assert report["libraries"]["lts"]["master"]["name"] == "pendulum/lts-master"
    assert not (tmp_path / "t1" / "library").exists() or not any(
        (tmp_path / "t1" / "library").iterdir())  # nothing had to be trained
    assert "| pendulum |" in md.read_text()


def test_references_cover_skills_whose_episodes_end_early(published):
    from evaluation.transition import reference_segments

    _, skills = published
    cartpole = skills["cartpole"]  # barely trained: the pole falls long before 200 steps
    config = TrialConfig(n_trials=1, reference_episodes=3)
    refs = reference_segments(cartpole, config)
    assert set(refs["labels"].tolist()) == {0, 1, 2, 3}
    assert refs["features"].shape == (len(refs["labels"]), 2)
    judge = SpectralJudge(4).fit(refs["features"], refs["labels"])
    assert 0.0 <= judge.purity <= 1.0
