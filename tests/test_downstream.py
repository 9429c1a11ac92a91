"""The downstream switching tasks by hand, the masters' env, and the benchmark command."""

import json
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import skilllib
from meta.downstream import DownstreamMetaEnv, top_two_latent
from skilllib.downstream import (
    CartPolePositionSchedule,
    HalfCheetahVelocitySchedule,
    MountainCarWaypoints,
    PendulumModeSchedule,
    run_episodes,
    task_ids,
)


class _Scripted:
    """A base env that plays back given observations (and terminations), whatever the action."""

    def __init__(self, observations, terminated=None):
        self.observations = [np.asarray(o, np.float64) for o in observations]
        self.terminated = terminated or [False] * len(self.observations)
        self.t = 0

    def reset(self, seed=None):
        self.t = 0
        return self.observations[0], {}

    def step(self, action):
        self.t += 1
        return self.observations[self.t], 0.0, self.terminated[self.t], False, {}

    def close(self):
        pass


def _play(task, observations, terminated=None, schedule=None):
    """Run ``task`` over scripted base observations: (rewards, infos, terminated, truncated)."""
    task.reset(seed=0)
    task._env = _Scripted(observations, terminated)
    task._base_obs = task._env.reset()[0]
    if schedule is not None:
        task._schedule = list(schedule)
    rewards, infos = [], []
    while True:
        _, reward, term, trunc, info = task.step(task.action_space.sample())
        rewards.append(reward)
        infos.append(info)
        if term or trunc:
            return np.array(rewards), infos, term, trunc


def _cheetah(velocities):
    obs = np.zeros((len(velocities), 17))
    obs[:, 8] = velocities
    return obs


def test_halfcheetah_velocity_schedule_by_hand():
    schedule = [-1.0, 0.5, 1.0, -0.5]
    v = np.zeros(1001)
    # segment 0 (steps 1..250): the last 100 steps average -0.75 (within 0.3 of -1): success
    v[1:251] = -0.75
    # segment 1: oscillating 0.5 +- 0.8 per step, mean 0.5: success (the rule is on the mean)
    v[251:501] = 0.5 + 0.8 * np.where(np.arange(250) % 2 == 0, 1, -1)
    # segment 2: right on target until its last 100 steps, which average 0.6: failure
    v[501:651], v[651:751] = 1.0, 0.6
    # segment 3: -0.5 exactly
    v[751:] = -0.5
    task = HalfCheetahVelocitySchedule()
    rewards, infos, term, trunc = _play(task, _cheetah(v), schedule=schedule)
    assert (term, trunc, len(rewards)) == (False, True, 1000)
    targets = np.repeat(schedule, 250)
    np.testing.assert_allclose(rewards, -np.abs(v[1:] - targets))
    assert [i["target"] for i in infos] == list(targets)
    assert [i["segment"] for i in infos] == list(np.repeat(range(4), 250))
    assert infos[-1]["success"] == 0.75 and "success" not in infos[-2]
    # the step that ends a segment says how it went, with that segment's target
    ended = [(t, i["target"], i["segment_success"]) for t, i in enumerate(infos)
             if "segment_success" in i]
    assert ended == [(249, -1.0, True), (499, 0.5, True), (749, 1.0, False), (999, -0.5, True)]
    sparse = HalfCheetahVelocitySchedule(sparse=True)
    rewards, infos, *_ = _play(sparse, _cheetah(v), schedule=schedule)
    assert rewards.sum() == 3 and list(np.flatnonzero(rewards)) == [249, 499, 999]
    assert infos[-1]["success"] == 0.75


def test_cartpole_position_schedule_by_hand():
    schedule = [1.0, -0.5, 0.0, 0.5]
    x = np.zeros(1001)
    x[1:251] = 0.9            # segment 0: |x - 1| = 0.1 <= 0.2 over its last 50: success
    x[251:501] = 0.0          # segment 1: |0 - (-0.5)| = 0.5: failure
    x[501:] = 0.0             # segment 2 on target, then the pole falls at step 600
    obs = np.zeros((1001, 4))
    obs[:, 0] = x
    fell = [False] * 1001
    fell[600] = True
    task = CartPolePositionSchedule()
    rewards, infos, term, trunc = _play(task, obs, fell, schedule=schedule)
    assert (term, trunc, len(rewards)) == (True, False, 600)
    targets = np.repeat(schedule, 250)[:600]
    np.testing.assert_allclose(rewards, 1 - np.abs(x[1:601] - targets) / 2.4)
    assert infos[-1]["success"] == 0.25  # the segments left after the fall fail
    assert [(t, i["target"], i["segment_success"]) for t, i in enumerate(infos)
            if "segment_success" in i] == [(249, 1.0, True), (499, -0.5, False),
                                           (599, 0.0, False)]  # the fall ends segment 2
    sparse = CartPolePositionSchedule(sparse=True)
    rewards, infos, *_ = _play(sparse, obs, fell, schedule=schedule)
    assert list(np.flatnonzero(rewards)) == [249] and infos[-1]["success"] == 0.25


def test_pendulum_mode_schedule_by_hand():
    schedule = [0, 2, 1]  # spin counter-clockwise, hang still, spin clockwise
    obs = np.zeros((601, 3))
    obs[:, 0] = 1.0
    obs[1:201, 2] = 4.0                      # segment 0: spinning +4: success
    obs[161:201:5, 2] = 2.0                  # 8 of its last 50 steps slow: 84 % fast, success
    obs[201:401, 0], obs[201:401, 2] = -0.95, 0.2   # segment 1: hanging, still: success
    obs[401:601, 2] = 3.5                    # segment 2: the wrong way: failure
    task = PendulumModeSchedule()
    rewards, infos, term, trunc = _play(task, obs, schedule=schedule)
    assert (term, trunc, len(rewards)) == (False, True, 600)
    np.testing.assert_allclose(rewards[:200], np.clip(obs[1:201, 2] / 3, -1, 1))
    np.testing.assert_allclose(rewards[200:400], 0.95 - 0.2 / 3)
    np.testing.assert_allclose(rewards[400:], -1.0)
    assert infos[-1]["success"] == pytest.approx(2 / 3)
    assert task.observation_space.contains(task._obs())
    np.testing.assert_array_equal(task._obs()[3:6], [0, 1, 0])  # the last segment's mode


def test_mountaincar_waypoints_by_hand():
    x = np.concatenate([np.linspace(-0.5, -1.05, 50), np.linspace(-1.05, 0.5, 100),
                        np.linspace(0.5, -0.9, 100), np.full(751, -0.9)])
    obs = np.stack([x, np.zeros_like(x)], axis=1)
    task = MountainCarWaypoints()
    rewards, infos, term, trunc = _play(task, obs)
    assert (term, trunc, len(rewards)) == (False, True, 1000)
    reached = [t for t, r in enumerate(rewards) if r >= 0.5]
    assert len(reached) == 2 and infos[-1]["success"] == 0.5
    # two waypoints reached, the third missed when time ran out
    assert [(t, i["target"], i["segment_success"]) for t, i in enumerate(infos)
            if "segment_success" in i] == [(reached[0], -1.0, True), (reached[1], 0.45, True),
                                           (999, -1.0, False)]
    sparse = MountainCarWaypoints(sparse=True)
    rewards, infos, *_ = _play(sparse, obs)
    assert rewards.sum() == 2 and infos[-1]["success"] == 0.5
    assert [i["segment"] for i in infos][reached[0]:reached[0] + 2] == [0, 1]
    # all four reached: the episode ends there, a success of 1
    x = np.concatenate([np.linspace(-0.5, -1.1, 20), np.linspace(-1.1, 0.5, 20),
                        np.linspace(0.5, -1.1, 20), np.linspace(-1.1, 0.5, 20), [0.5] * 921])
    rewards, infos, term, _ = _play(MountainCarWaypoints(sparse=True),
                                    np.stack([x, np.zeros_like(x)], axis=1))
    assert term and len(rewards) < 100 and rewards.sum() == 4 and infos[-1]["success"] == 1.0


@pytest.mark.parametrize("task_id", task_ids())
def test_every_task_passes_gymnasiums_and_sb3s_checks(task_id):
    env = gym.make(task_id)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*(infinity|symmetric and normalized).*")
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)
    obs, info = env.reset(seed=1)
    base_dim = env.unwrapped.base_dim
    clocks = 1 + env.unwrapped.edition  # the second edition adds the episode's share left
    assert obs.shape == (base_dim + len(env.unwrapped.feature_low) + clocks,)
    assert obs[-1] == 1.0 and "target" in info  # a segment's (an episode's) share left


@pytest.mark.parametrize("cls", [HalfCheetahVelocitySchedule, CartPolePositionSchedule,
                                 PendulumModeSchedule])
def test_schedules_come_from_the_seed_and_never_repeat_a_target(cls):
    task = cls()
    schedules = []
    for seed in range(60):
        obs, _ = task.reset(seed=seed)
        again, _ = task.reset(seed=seed)
        np.testing.assert_array_equal(obs, again)
        schedules.append(tuple(task._schedule))
        assert all(a != b for a, b in zip(task._schedule, task._schedule[1:]))
        assert set(task._schedule) <= set(task.targets)
    k, n = len(task.targets), task.n_segments
    assert len(set(schedules)) >= min(k * (k - 1) ** (n - 1), 20)  # the seed decides
    assert {s[0] for s in schedules} == set(task.targets)


def test_registration_imports_no_torch():
    code = ("import sys, gymnasium, skilllib; "
            "env = gymnasium.make('skilllib/HalfCheetahVelocityScheduleSparse-v0'); "
            "env.reset(seed=0); print('torch' in sys.modules, env.unwrapped.sparse)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.split() == ["False", "True"]
    assert set(task_ids()) <= set(gym.registry)


def test_top_two_latent_by_hand():
    w = np.array([[0.1, 0.6, 0.3, 0.0], [0.25, 0.25, 0.5, 0.0], [0.0, 0.0, 0.0, 1.0]])
    # ties go to the lower index
    np.testing.assert_allclose(top_two_latent(w), [[0, 2 / 3, 1 / 3, 0], [1 / 3, 0, 2 / 3, 0],
                                                   [0.0, 0.0, 0.0, 1.0]], atol=1e-6)


def test_a_master_step_runs_the_chosen_skill_for_hold_steps():
    skills = skilllib.pretrained().load("pendulum/lts")
    env = DownstreamMetaEnv(skills, "skilllib/PendulumModeSchedule-v0", mode="select", hold=7)
    obs, _ = env.reset(seed=4)
    twin = gym.make("skilllib/PendulumModeSchedule-v0").unwrapped
    expected, _ = twin.reset(seed=4)
    np.testing.assert_array_equal(obs, expected)
    total = 0.0
    for _ in range(7):
        expected, reward, *_ = twin.step(skills.act(expected[:3], skills.latent(2)))
        total += reward
    obs, reward, *_ = env.step(2)
    np.testing.assert_allclose(obs, expected)
    assert reward == pytest.approx(total)
    with pytest.raises(ValueError, match="a library of another env"):
        DownstreamMetaEnv(skills, "skilllib/CartPolePositionSchedule-v0")


@pytest.mark.parametrize("env_key, task, mode", [
    ("pendulum", "skilllib/PendulumModeSchedule-v1", "weights"),
    ("cartpole", "skilllib/CartPolePositionSchedule-v1", "latent"),
    ("mountaincar-continuous", "skilllib/MountainCarWaypoints-v1", "select")])
def test_a_batch_of_master_envs_steps_as_each_alone(env_key, task, mode):
    from stable_baselines3.common.vec_env import DummyVecEnv

    from meta.downstream import DownstreamMetaVecEnv

    skills = skilllib.pretrained().load(f"{env_key}/lts")

    def make():
        return DownstreamMetaEnv(skills, task, mode, hold=9)

    batched, alone = DownstreamMetaVecEnv([make] * 3), DummyVecEnv([make] * 3)
    for vec in (batched, alone):
        vec.seed(40)
    obs = [batched.reset(), alone.reset()]
    np.testing.assert_array_equal(*obs)
    space = make().action_space
    space.seed(5)
    ended = 0
    decisions = make().task.horizon // 9 + 20  # past an episode's end: the auto-reset and
    for _ in range(decisions):  # the terminal_observation
        actions = np.stack([space.sample() for _ in range(3)])
        (o1, r1, d1, i1), (o2, r2, d2, i2) = batched.step(actions), alone.step(actions)
        np.testing.assert_allclose(o1, o2, atol=1e-5)
        np.testing.assert_allclose(r1, r2, rtol=1e-5, atol=1e-5)
        np.testing.assert_array_equal(d1, d2)
        for a, b in zip(i1, i2):
            assert a.keys() == b.keys() and a["segments_ended"] == b["segments_ended"]
            assert a["TimeLimit.truncated"] == b["TimeLimit.truncated"]
            if "terminal_observation" in a:
                np.testing.assert_allclose(a["terminal_observation"], b["terminal_observation"],
                                           atol=1e-5)
        ended += int(d1.sum())
    assert ended > 0
    with pytest.raises(ValueError, match="share one skill set, mode and hold"):
        DownstreamMetaEnv.step_batch([make(), DownstreamMetaEnv(skills, task, mode, hold=3)],
                                     [space.sample()] * 2)


def test_run_episodes_reports_each_episodes_success():
    env_id = "skilllib/CartPolePositionSchedule-v0"
    result = run_episodes(lambda: gym.make(env_id), lambda obs: np.zeros(len(obs), int), [1, 2])
    assert result["success"] == [0.0, 0.0] and all(0 < r < 30 for r in result["return"])
    # pushing left, the pole falls inside the first segment: one failed segment each
    assert [len(e) for e in result["segments"]] == [1, 1]
    assert all(e[0][1] is False for e in result["segments"])


def test_a_master_env_reports_the_segments_that_end_inside_a_decision():
    skills = skilllib.pretrained().load("pendulum/lts")
    # hold 7 does not divide the 200-step segments: segments end inside decisions
    result = run_episodes(
        lambda: DownstreamMetaEnv(skills, "skilllib/PendulumModeSchedule-v0", "select", 7),
        lambda obs: np.full(len(obs), 2), [3])
    twin = run_episodes(lambda: gym.make("skilllib/PendulumModeSchedule-v0"),
                        lambda obs: skills.act(obs[:, :3], skills.latent(2)), [3])
    assert len(result["segments"][0]) == 3
    assert result["segments"] == twin["segments"]
    assert np.mean([ok for _, ok in result["segments"][0]]) == result["success"][0]


def test_coverage_holds_each_primitive_alone_per_target():
    from meta.downstream import primitive_coverage

    skills = skilllib.pretrained().load("pendulum/lts")
    seeds = [1_000_000, 1_000_001, 1_000_002]
    cover = primitive_coverage(skills, "skilllib/PendulumModeSchedule-v0", seeds)
    assert cover["labels"] == ["spin counter-clockwise", "spin clockwise", "hang still"]
    assert cover["targets"] == ["0", "1", "2"] and len(cover["per_primitive"]) == 4
    assert sum(cover["segments"]) == 9 and cover["episodes"] == 3  # 3 episodes, 3 segments
    # each primitive's shares, by hand from the same episodes run with it alone
    for i, row in enumerate(cover["per_primitive"]):
        alone = run_episodes(
            lambda: DownstreamMetaEnv(skills, "skilllib/PendulumModeSchedule-v0", "select"),
            lambda obs, i=i: np.full(len(obs), i), seeds)
        won = {t: [ok for e in alone["segments"] for target, ok in e if str(target) == t]
               for t in cover["targets"]}
        assert row == [np.mean(won[t]) if won[t] else None for t in cover["targets"]]
    assert cover["best"] == [max((r[k] for r in cover["per_primitive"] if r[k] is not None),
                                 default=None) for k in range(3)]


@pytest.mark.slow
def test_the_command_writes_its_report_on_a_tiny_budget(tmp_path, capsys):
    from skilllib.cli import main

    out = tmp_path / "report"
    assert main(["downstream", "--tasks", "PendulumModeScheduleSparse", "--methods",
                 "sac,lts-latent,diayn-select,lts-oracle,lts-random", "--seeds", "0,1",
                 "--budget-scale", "0.01", "--episodes", "2", "--executor", "serial", "--quiet",
                 "--out", str(out)]) == 0
    assert "# Downstream tasks" in capsys.readouterr().out
    report = json.loads((out / "report.json").read_text())
    task = report["tasks"]["skilllib/PendulumModeScheduleSparse-v1"]  # a bare name: -v1
    assert task["budget_steps"] == 1000 and sorted(task["methods"]) == [
        "diayn-select", "lts-latent", "lts-oracle", "lts-random", "sac"]
    for name, m in task["methods"].items():
        assert m["seeds"] == [0, 1] and len(m["success"]) == len(m["return"]) == 2
        # every seed's held-out episodes, each episode's success; the mean is theirs
        assert [len(e) for e in m["episode_success"]] == [2, 2]
        assert m["success"] == [float(np.mean(e)) for e in m["episode_success"]]
        assert m["success_interval95"][0] <= m["success_mean"] <= m["success_interval95"][1]
        assert m["iqm_interval95"][0] <= m["iqm"] <= m["iqm_interval95"][1]
        if name.endswith(("-oracle", "-random")):  # a baseline trains nothing: one point
            assert m["curve"]["steps"] == [1000] and m["trained_steps"] == [0, 0]
            assert m["validation_success"] == [None, None]
            assert m["steps_to_80"] == [0 if x >= 0.8 else None for x in m["success"]]
            continue
        assert m["curve"]["steps"] == [50, 125, 250, 500, 1000]
        assert [len(row) for row in m["curve"]["success"]] == [2] * 5
        assert m["success"] == m["curve"]["success"][-1]  # the budget is the last checkpoint
        assert len(m["steps_to_80"]) == 2 and m["budget_steps"] == 1000
        assert m["pretrain_steps"] == (None if name == "sac" else 100_000)
        masters = name != "sac"
        assert all((v is not None) == masters for v in m["validation_success"])
    assert task["best"] == {"lts": "lts-latent", "diayn": "diayn-select"}  # the only ones
    pairs = [(c["a"], c["b"]) for c in task["comparisons"]]
    assert pairs == [("best-lts", "sac"), ("best-diayn", "sac"), ("best-lts", "best-diayn"),
                     ("best-lts", "lts-oracle")]
    assert set(task["shortcuts"]["success"]) >= {"random-actions", "energy-pump"}
    for name in ("report.md", "final_success.png", "curves_PendulumModeScheduleSparse-v1.png"):
        assert (out / name).stat().st_size > 0
    # what each library the masters drove holds for the task (the dense twin's rules)
    refs = {ref for m in task["methods"].values() for ref in m["skills"] if ref}
    assert set(task["coverage"]) == refs and len(refs) == 2
    for cover in task["coverage"].values():
        assert len(cover["best"]) == 5 and sum(cover["segments"]) == 2 * 5
    md = (out / "report.md").read_text()
    assert "primitives held alone" in md and "Scripted shortcuts" in md
    assert len(list((out / "jobs").glob("coverage-*.json"))) == 2
    # README's block, as bench/results_page.py writes it from this report: SAC, each library's
    # best master (its mode) and its oracle with their intervals, the claims in words
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from results_page import downstream_lines

    lines = downstream_lines(out / "report.json")
    (row,) = [line for line in lines if line.startswith("| PendulumModeScheduleSparse-v1 ")]
    cells = [c.strip() for c in row.strip("|").split("|")]
    methods = task["methods"]
    low, high = methods["sac"]["success_interval95"]
    assert cells[:3] == ["PendulumModeScheduleSparse-v1", "1k",
                         f"{methods['sac']['success_mean']:.2f} [{low:.2f}, {high:.2f}]"]
    assert cells[3].endswith("(latent)") and cells[5].endswith("(select)")
    assert cells[6] == "—"  # DIAYN's oracle was not run
    (said,) = [line for line in lines if line.startswith("- PendulumModeScheduleSparse-v1")]
    verdicts = {c["a"][5:]: c["verdict"] for c in task["comparisons"] if c["b"] == "sac"}
    for family, verdict in verdicts.items():
        word = ("above" if verdict.startswith(f"{task['best'][family]} > ") else
                "below" if verdict.startswith("sac > ") else "ties")
        assert f"{family} {word} SAC" in said
    # the report's figures are the jobs' own: each seed's success at every checkpoint and its
    # return at the budget, as the job that trained it saved them
    for name, m in task["methods"].items():
        if name.startswith("lts-") and name != "lts-latent":
            continue
        for s, seed in enumerate(m["seeds"]):
            saved = json.loads((out / "jobs" / f"pendulum-mode-sparse-v1-{name}-seed{seed}.json")
                               .read_text())["result"]
            assert [p["success"] for p in saved["curve"]] == [row[s] for row in
                                                              m["curve"]["success"]]
            assert saved["curve"][-1]["return"] == m["return"][s]
            assert saved["skills"] == m["skills"][s]
            assert saved["curve"][-1]["episode_success"] == m["episode_success"][s]


def test_the_command_refuses_an_unknown_task_or_method(tmp_path, capsys):
    from skilllib.cli import main

    for args, needle in ((["--tasks", "NoSuchTask-v3"], "unknown task 'NoSuchTask-v3'"),
                         (["--tasks", "Acrobot-v1"],  # an env gymnasium makes, but no task
                          "'Acrobot-v1' is a AcrobotEnv, not a skilllib.downstream.SwitchingTask"),
                         (["--tasks", "gone_module_xyz:MyTask-v0"], "gone_module_xyz"),
                         (["--methods", "sac,ppo"], "unknown 'ppo'"),
                         (["--extend", "NoSuchTask-v9"], "unknown task 'NoSuchTask-v9'")):
        assert main(["downstream", *args, "--out", str(tmp_path / "r")]) == 2
        assert needle in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
    # a library root that lacks a family the run drives: named, with the families it holds
    import shutil

    shutil.copytree(skilllib.pretrained().root / "pendulum/lts", tmp_path / "lib/pendulum/lts")
    args = ["downstream", "--library", str(tmp_path / "lib"), "--tasks", "PendulumModeSchedule",
            "--out", str(tmp_path / "r")]
    assert main(args) == 2
    assert ("drives the library pendulum/diayn (diayn-select), which" in
            (err := capsys.readouterr().err)) and "(--families; held for pendulum: lts)" in err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("mode", ["select", "weights", "latent", "grid", "latent-flat"])
def test_a_tiny_master_runs_through_onnx_as_its_sb3_policy(tmp_path, mode):
    import onnxruntime as ort

    from meta.downstream import train_master

    skills = skilllib.pretrained().load("pendulum/lts")
    result = train_master(skills, "skilllib/PendulumModeSchedule-v0", mode, 640, [320, 640],
                          seed=0, eval_seeds=[5, 6], hold=10, n_envs=2, n_steps=16,
                          batch_size=32, n_epochs=1, out_dir=tmp_path)
    assert [p["steps"] for p in result["curve"]] == [320, 640]
    fields = json.loads((tmp_path / "export.json").read_text())
    assert fields["kind"] == "meta" and fields["downstream"]["mode"] == mode
    session = ort.InferenceSession(str(tmp_path / "policy.onnx"),
                                   providers=["CPUExecutionProvider"])
    obs = np.random.default_rng(0).normal(size=(32, 7)).astype(np.float32)
    got = session.run(None, {"obs": obs})[0]
    want = result["model"].predict(obs, deterministic=True)[0]
    if mode in ("weights", "latent"):
        np.testing.assert_allclose(got, want, atol=1e-5)
    else:
        np.testing.assert_array_equal(got.reshape(want.shape), want)
    # it publishes as a meta entry of a library, its curve and held-out figures in the manifest
    lib = skilllib.SkillLibrary(tmp_path / "lib")
    version = lib.publish(tmp_path, "pendulum/lts-mode-master")
    manifest = lib.manifest("pendulum/lts-mode-master", version)
    assert manifest["kind"] == "meta" and manifest["downstream"]["task"] == fields["task"]["id"]
    assert manifest["metrics"]["heldout_success"] == result["curve"][-1]["success"]


@pytest.mark.slow
def test_published_masters_reproduce_their_figures_without_training(tmp_path, capsys):
    from skilllib.cli import main

    lib = tmp_path / "lib"
    import shutil

    # the skills (and their Table 1 masters), not the shipped downstream masters
    shutil.copytree(skilllib.pretrained().root / "pendulum", lib / "pendulum",
                    ignore=shutil.ignore_patterns("*-mode-master", "*-mode-sparse-master"))
    common = ["--tasks", "PendulumModeSchedule", "--methods", "sac,lts-latent,diayn-select",
              "--seeds", "0", "--budget-scale", "0.01", "--episodes", "3", "--executor",
              "serial", "--quiet", "--library", str(lib)]
    assert main(["downstream", *common, "--publish", "--out", str(tmp_path / "trained")]) == 0
    out = capsys.readouterr().out
    assert '"published": "pendulum/lts-latent-mode-v1-master@1"' in out
    assert main(["downstream", *common, "--evaluate-only", "--reference",
                 str(tmp_path / "trained" / "report.json"), "--out", str(tmp_path / "again")]) == 0
    trained = json.loads((tmp_path / "trained" / "report.json").read_text())
    again = json.loads((tmp_path / "again" / "report.json").read_text())
    assert again["evaluate_only"] and again["reproduced"] == {"masters": 2, "exact": 2,
                                                                "max_abs_diff": 0.0}
    for name in ("sac", "lts-latent", "diayn-select"):
        a = again["tasks"]["skilllib/PendulumModeSchedule-v1"]["methods"][name]
        t = trained["tasks"]["skilllib/PendulumModeSchedule-v1"]["methods"][name]
        assert (a["success"], a["curve"]) == (t["success"], t["curve"]), name
        assert a["validation_success"] == t["validation_success"], name
    # a master of other skills is refused
    from meta.downstream import load_downstream_master
    from skilllib.errors import ManifestError

    other = skilllib.SkillLibrary(lib)
    with pytest.raises(ManifestError, match="was trained on skills"):
        load_downstream_master(other, "pendulum/lts-latent-mode-v1-master", 1,
                               other.load("pendulum/diayn"))


@pytest.mark.slow
def test_a_stopped_run_resumes_and_earlier_reports_join(tmp_path, capsys):
    from skilllib.cli import main

    out = tmp_path / "report"
    common = ["--tasks", "PendulumModeSchedule", "--seeds", "0", "--budget-scale", "0.01",
              "--episodes", "2", "--executor", "serial"]
    assert main(["downstream", *common, "--methods", "sac,lts-select", "--out", str(out)]) == 0
    first = json.loads((out / "report.json").read_text())
    lib = skilllib.pretrained()
    version = lib.resolve("pendulum/lts")
    assert sorted(p.name for p in (out / "jobs").iterdir()) == [
        f"coverage-pendulum-mode-v1-pendulum-lts-v{version}.json",
        "pendulum-mode-v1-lts-select-seed0.json", "pendulum-mode-v1-sac-seed0.json",
        "shortcuts-pendulum-mode-v1.json"]
    capsys.readouterr()
    # the same run again trains nothing: both results are reused, the report is the same
    assert main(["downstream", *common, "--methods", "sac,lts-select", "--out", str(out)]) == 0
    assert "2 of 2 jobs already done" in capsys.readouterr().err
    again = json.loads((out / "report.json").read_text())
    assert again["tasks"] == first["tasks"]
    (out / "jobs" / "pendulum-mode-v1-sac-seed0.json").write_text("{not json")
    assert main(["downstream", *common, "--methods", "sac,lts-select", "--out", str(out)]) == 0
    assert "1 of 2 jobs already done" in capsys.readouterr().err
    assert json.loads((out / "jobs" / "pendulum-mode-v1-sac-seed0.json").read_text())["job"][
        "method"] == "sac"  # the unreadable result was retrained (same seed: same figures)
    sac = json.loads((out / "report.json").read_text())["tasks"][
        "skilllib/PendulumModeSchedule-v1"]["methods"]["sac"]
    was = first["tasks"]["skilllib/PendulumModeSchedule-v1"]["methods"]["sac"]
    assert (sac["success"], sac["curve"]) == (was["success"], was["curve"])
    # a run of one method joins an earlier report's other rows; its own rows replace theirs
    other = tmp_path / "other"
    assert main(["downstream", *common, "--methods", "lts-latent", "--quiet", "--include",
                 str(out / "report.json"), "--out", str(other)]) == 0
    joined = json.loads((other / "report.json").read_text())
    methods = joined["tasks"]["skilllib/PendulumModeSchedule-v1"]["methods"]
    assert sorted(methods) == ["lts-latent", "lts-select", "sac"]
    old = first["tasks"]["skilllib/PendulumModeSchedule-v1"]["methods"]
    for name in ("lts-select", "sac"):
        assert (methods[name]["success"], methods[name]["curve"]) == (
            old[name]["success"], old[name]["curve"]), name
        assert methods[name]["episode_success"] == old[name]["episode_success"], name
    assert joined["included"] == [str(out / "report.json")]
    assert main(["downstream", *common, "--include", str(tmp_path / "nope.json"),
                 "--out", str(tmp_path / "x")]) == 2
    assert "nope.json" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()  # refused before any job ran


def test_a_benchmark_runs_in_parts_and_reports_from_the_saved_jobs(tmp_path, capsys):
    import shutil

    from skilllib.cli import main

    out = tmp_path / "run"
    common = ["--tasks", "PendulumModeSchedule", "--seeds", "0", "--budget-scale", "0.01",
              "--episodes", "2", "--executor", "serial", "--out", str(out)]
    for part in ("sac", "lts-select"):  # e.g. one part per session or machine
        assert main(["downstream", *common, "--methods", part, "--no-report", "--quiet"]) == 0
        assert "the jobs are saved in" in capsys.readouterr().out
    assert sorted(p.name for p in (out / "jobs").iterdir()) == [
        "pendulum-mode-v1-lts-select-seed0.json", "pendulum-mode-v1-sac-seed0.json"]
    assert not (out / "report.json").exists()
    # a master's export is not needed to report its saved result (only to publish it)
    shutil.rmtree(out / "masters")
    assert main(["downstream", *common, "--methods", "sac,lts-select"]) == 0
    assert "2 of 2 jobs already done" in capsys.readouterr().err
    methods = json.loads((out / "report.json").read_text())["tasks"][
        "skilllib/PendulumModeSchedule-v1"]["methods"]
    assert sorted(methods) == ["lts-select", "sac"]
    assert main(["downstream", *common, "--no-report", "--publish", "--library",
                 str(tmp_path / "lib")]) == 2
    assert "--no-report" in capsys.readouterr().err


def test_the_report_answers_whether_sac_past_the_budget_catches_up():
    from evaluation.downstream_report import expectations

    def method(success, steps, curve):
        return {"success_mean": success, "steps_to_80": [None],
                "curve": {"steps": steps, "success": curve}}

    task = {"budget_steps": 1000, "methods": {
        "lts-select": method(0.5, [500, 1000], [[0.2], [0.5]]),
        "sac": method(0.1, [500, 1000, 2000, 4000], [[0.0], [0.1], [0.3], [0.6]])}}
    (line,) = [x for x in expectations({"tasks": {"t": task}}) if "the budget (" in x]
    assert line == ("- `t`: SAC from scratch at 4× the budget (4k): 0.60 against the best LTS "
                    "master's 0.50 at 1× (caught up)")
    task["methods"]["sac"]["curve"]["success"][-1] = [0.2]
    assert "0.20 against the best LTS master's 0.50 at 1× (not caught up)" in " ".join(
        expectations({"tasks": {"t": task}}))
    task["methods"]["sac"]["curve"] = {"steps": [500, 1000], "success": [[0.0], [0.1]]}
    assert not [x for x in expectations({"tasks": {"t": task}}) if "the budget (" in x]


def test_the_report_says_what_each_familys_primitives_hold_a_variant_among_them():
    from evaluation.downstream_report import expectations

    def held(best):  # a coverage entry: the best primitive's share per target
        return {"labels": ["a", "b", "c"], "best": best}

    task = {"budget_steps": 1000, "methods": {
        "lts-select": {"success_mean": 0.2, "steps_to_80": [None]},
        "lts-spread-select": {"success_mean": 0.6, "steps_to_80": [None]}},
        "coverage": {"cartpole/lts@4": held([0.9, 0.1, 0.0]),
                     "cartpole/lts-spread@3": held([0.9, 0.8, 0.6])}}
    said = [x for x in expectations({"tasks": {"t": task}}) if "performs alone" in x]
    assert said == ["- `t`: targets a LTS primitive performs alone (≥ 50% of its segments), of "
                    "3: 1 (per library: cartpole/lts@4)",
                    "- `t`: targets a LTS-SPREAD primitive performs alone (≥ 50% of its "
                    "segments), of 3: 3 (per library: cartpole/lts-spread@3)"]


def test_a_variant_family_runs_where_its_env_has_it(tmp_path):
    import shutil

    from evaluation.downstream_stats import pairs_for, split_method
    from export.benchmark import Benchmark, methods_for, plan_jobs
    from skilllib.errors import InvalidInputError

    shipped = skilllib.pretrained().root
    for name in ("cartpole/lts", "cartpole/diayn", "pendulum/lts", "pendulum/diayn"):
        shutil.copytree(shipped / name, tmp_path / name)
    shutil.copytree(shipped / "cartpole/lts", tmp_path / "cartpole/lts-spread")
    for manifest in (tmp_path / "cartpole/lts-spread").glob("*/manifest.json"):
        fields = json.loads(manifest.read_text())  # the same skills under the variant's name
        manifest.write_text(json.dumps({**fields, "name": "cartpole/lts-spread"}))
    bench = Benchmark(out=tmp_path / "out", tasks=["CartPolePositionSchedule",
                                                   "PendulumModeSchedule"],
                      methods="all", families=["lts", "diayn", "lts-spread"],
                      library=tmp_path, seeds=[0])
    jobs = plan_jobs(bench)
    spread = {(j["task"], j["method"]) for j in jobs if j["method"].startswith("lts-spread")}
    assert spread == {("skilllib/CartPolePositionSchedule-v1", f"lts-spread-{m}")
                      for m in ("select", "weights", "latent", "grid", "latent-flat", "baselines")}
    assert {j["skills"].split("@")[0] for j in jobs if j["method"].startswith("lts-spread")} == {
        "cartpole/lts-spread"}
    # a baseline job per (task, family, seed) holds the family's baselines, an LTS family's
    # latent oracle among them (a DIAYN family has none)
    (baseline,) = [j for j in jobs if j["method"] == "lts-spread-baselines"]
    assert baseline["picked"] == ["lts-spread-random", "lts-spread-best-primitive",
                                  "lts-spread-oracle", "lts-spread-latent-oracle"]
    assert baseline["latent_episodes"] == 5
    (diayn,) = [j for j in jobs if j["method"] == "diayn-baselines" and "CartPole" in j["task"]]
    assert diayn["picked"] == ["diayn-random", "diayn-best-primitive", "diayn-oracle"]
    assert diayn["latent_episodes"] is None
    assert split_method("lts-spread-latent-flat") == ("lts-spread", "latent-flat")
    assert split_method("diayn-best-primitive") == ("diayn", "best-primitive")
    assert split_method("lts-latent-oracle") == ("lts", "latent-oracle")
    assert split_method("sac") == (None, None)
    assert ("best-lts-spread", "best-lts") in pairs_for(methods_for(["lts", "lts-spread"]))
    with pytest.raises(InvalidInputError, match="family 'ppo'"):
        Benchmark(families=["lts", "ppo"])


def test_sac_is_extended_to_a_masters_cost_counted_whole_on_the_extended_tasks(tmp_path):
    from export.benchmark import EXTENDED, Benchmark, plan_jobs, sac_budgets
    from skilllib.errors import InvalidInputError

    sparse = "skilllib/CartPolePositionScheduleSparse-v1"
    assert sparse in EXTENDED and "skilllib/PendulumModeSchedule-v1" not in EXTENDED
    lib = skilllib.pretrained()
    pretrain = max(lib.manifest(f"cartpole/{a}", v)["training"]["steps"]
                   for a in ("lts", "diayn") for v in lib.versions(f"cartpole/{a}"))
    tasks = ["PendulumModeSchedule", "CartPolePositionScheduleSparse"]

    def sac_jobs(**given):
        bench = Benchmark(out=tmp_path, tasks=tasks, methods=["sac"], seeds=[0], **given)
        return {j["task"]: j for j in plan_jobs(bench)}, bench

    jobs, bench = sac_jobs()
    budget = jobs[sparse]["budget_steps"]
    # by default to the most pretrained library's pretraining + the budget, in whole budgets
    extend = sac_budgets(bench, lib, "cartpole", budget)
    assert extend == -(-(pretrain + budget) // budget) and extend * budget >= pretrain + budget
    assert jobs[sparse]["train_steps"] == extend * budget
    assert jobs[sparse]["checkpoints"][-extend:] == [k * budget for k in range(1, extend + 1)]
    other = jobs["skilllib/PendulumModeSchedule-v1"]
    assert other["train_steps"] == other["budget_steps"]  # a task not extended: the budget
    jobs, _ = sac_jobs(sac_extend=2)  # a stated number of budgets
    assert jobs[sparse]["train_steps"] == 2 * budget
    jobs, _ = sac_jobs(quick=True)  # a smoke run is never extended
    assert jobs[sparse]["train_steps"] == jobs[sparse]["budget_steps"]
    # any task may be named (a user's too): Pendulum's then, CartPole's not
    jobs, bench = sac_jobs(extend_tasks=["PendulumModeSchedule"])
    pendulum = jobs["skilllib/PendulumModeSchedule-v1"]
    extend = sac_budgets(bench, lib, "pendulum", pendulum["budget_steps"])
    assert extend > 1 and pendulum["train_steps"] == extend * pendulum["budget_steps"]
    assert jobs[sparse]["train_steps"] == jobs[sparse]["budget_steps"]
    jobs, _ = sac_jobs(extend_tasks=[])  # none
    assert all(j["train_steps"] == j["budget_steps"] for j in jobs.values())
    with pytest.raises(InvalidInputError, match="unknown task 'NoSuchTask-v9'"):
        sac_jobs(extend_tasks=["NoSuchTask-v9"])
    with pytest.raises(InvalidInputError, match="sac_extend must be >= 1, got 0"):
        Benchmark(sac_extend=0)


@pytest.mark.parametrize("learner,mode", [("dqn", "select"), ("ppo", "weights")])
def test_a_master_trained_past_its_budget_explores_as_the_budgets_run(learner, mode):
    from meta.downstream import train_master
    from skilllib.errors import InvalidInputError

    skills = skilllib.pretrained().load("pendulum/lts")
    small = {"n_envs": 2} | ({"n_steps": 16, "batch_size": 32, "n_epochs": 1}
                             if learner == "ppo" else {"learning_starts": 10})
    task = "skilllib/PendulumModeSchedule-v1"

    def run(total, **given):
        return train_master(skills, task, mode, total, [800, 1600, 2400], seed=3,
                            eval_seeds=[5, 6], hold=10, learner=learner, **small, **given)

    budget, past = run(800), run(2400, schedule_steps=800)
    assert [p["steps"] for p in past["curve"]] == [800, 1600, 2400]
    assert 2400 - 320 < past["trained_steps"] <= 2400  # whole rollouts (PPO: 320 base steps)
    # through the budget it is the budget's run, to the last update (DQN's epsilon decayed over
    # a fifth of the budget's decisions, not of the whole run's, and stays at its floor after)
    assert past["curve"][0] == budget["curve"][0]
    if learner == "dqn":
        assert past["model"].exploration_rate == budget["model"].exploration_rate == 0.05
    assert past["curve"][1:] != [past["curve"][0]] * 2  # and then it trained on
    with pytest.raises(InvalidInputError, match=r"schedule_steps must be in .* got 3000"):
        run(2400, schedule_steps=3000)


def _rising(job, before, after):
    """A saved result of ``job`` whose success is ``before`` at half its budget, then
    ``after``."""
    budget = job["budget_steps"]
    return {"task": job["task"], "method": job["method"], "seed": job["seed"],
            "curve": [{"steps": budget // 2, "success": before},
                      {"steps": budget, "success": after}]}


def test_masters_still_rising_at_the_budget_train_on_past_it_on_the_extended_tasks(tmp_path):
    from export.benchmark import (
        Benchmark,
        _signature,
        plan_jobs,
        plan_past_budget,
        sac_budgets,
    )

    tasks = ["CartPolePositionScheduleSparse", "PendulumModeSchedule"]
    bench = Benchmark(out=tmp_path, tasks=tasks, methods=["sac", "lts-select", "diayn-select"],
                      seeds=[0, 1])
    jobs = plan_jobs(bench)
    # lts-select rises by 0.05 on average (0.1 and 0.0), diayn-select by less (0.04)
    rise = {"lts-select": (0.1, 0.0), "diayn-select": (0.04, 0.04), "sac": (0.5, 0.5)}
    results = [_rising(j, 0.1, 0.1 + rise[j["method"]][j["seed"]]) for j in jobs]
    past = plan_past_budget(bench, jobs, results)
    sparse = "skilllib/CartPolePositionScheduleSparse-v1"  # Pendulum's task is not extended
    assert [(j["task"], j["method"], j["seed"]) for j in past] == [
        (sparse, "lts-select", 0), (sparse, "lts-select", 1)]
    budget = past[0]["budget_steps"]
    extend = sac_budgets(bench, bench.library_store(), "cartpole", budget)
    for job, seed in zip(past, (0, 1)):
        (first,) = [j for j in jobs if (j["task"], j["method"], j["seed"]) ==
                    (sparse, "lts-select", seed)]
        assert job["train_steps"] == extend * budget == jobs[0]["train_steps"]  # SAC's reach
        assert job["schedule_steps"] == budget and job["skills"] == first["skills"]
        assert job["checkpoints"] == [k * budget for k in range(1, extend + 1)]
        assert job["export_dir"] is None and job["validation_seeds"] == []
        assert job["result_path"].endswith(f"lts-select-seed{seed}-past.json")
        assert _signature(job) != _signature(first)
        assert _signature(first) == {k: first.get(k) for k in _signature(first)}
    for given in ({"sac_extend": 1}, {"quick": True}, {"extend_tasks": []}):
        other = Benchmark(out=tmp_path, tasks=tasks, methods=["lts-select"], seeds=[0, 1],
                          **given)
        mine = plan_jobs(other)
        assert plan_past_budget(other, mine, [_rising(j, 0.0, 1.0) for j in mine]) == []


@pytest.mark.slow
def test_a_run_trains_its_rising_masters_past_the_budget_and_reports_them(tmp_path,
                                                                          monkeypatch):
    from export.benchmark import Benchmark, run_benchmark
    from skilllib.parallel import Executor

    monkeypatch.setattr("export.benchmark.STILL_RISING", -1.0)  # every master "still rising"
    bench = Benchmark(out=tmp_path, tasks=["CartPolePositionScheduleSparse"],
                      methods=["sac", "diayn-select"], seeds=[0], budget=2000, sac_extend=2,
                      episodes=2)
    run_benchmark(bench, Executor("serial"), quiet=True)
    saved = json.loads((tmp_path / "jobs" / "cartpole-position-sparse-v1-diayn-select-seed0-"
                                             "past.json").read_text())
    assert saved["job"]["schedule_steps"] == 2000 and saved["job"]["train_steps"] == 4000
    first = json.loads((tmp_path / "jobs" / "cartpole-position-sparse-v1-diayn-select-seed0.json"
                        ).read_text())["result"]
    assert saved["result"]["curve"][0] == first["curve"][-1]  # through the budget: its run
    report = json.loads((tmp_path / "report.json").read_text())
    m = report["tasks"]["skilllib/CartPolePositionScheduleSparse-v1"]["methods"]
    past = m["diayn-select"]["past_budget"]
    assert past["steps"] == [2000, 4000] and past["seeds"] == [0]
    assert past["success"] == [[p["success"]] for p in saved["result"]["curve"]]
    assert "past_budget" not in m["sac"]  # SAC's own curve goes past the budget
    sac = json.loads((tmp_path / "jobs" / "cartpole-position-sparse-v1-sac-seed0.json"
                      ).read_text())["result"]
    assert m["sac"]["episode_success_past_budget"] == {  # its episodes there, to compare at a cost
        "steps": [4000], "success": [[sac["curve"][-1]["episode_success"]]]}
    comparisons = report["tasks"]["skilllib/CartPolePositionScheduleSparse-v1"]["comparisons"]
    assert not [c for c in comparisons if "b_steps" in c]  # SAC not trained to 802k
    assert m["diayn-select"]["curve"]["steps"][-1] == 2000  # the budget's run stays the figure
    md = (tmp_path / "report.md").read_text()
    assert "Masters still rising at the budget" in md
    assert "`diayn-select`, still rising at the budget, trained on to 2× it (4k)" in md
    # README's block names the chosen master's figure past the budget
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from results_page import downstream_lines

    (said,) = [line for line in downstream_lines(tmp_path / "report.json")
               if line.startswith("- CartPolePositionScheduleSparse-v1")]
    assert (f"`diayn-select` trained on past the budget: {past['success_mean'][1]:.2f} at 4k"
            in said)
    # a second run reuses every job, the past one too
    before = (tmp_path / "jobs" / "cartpole-position-sparse-v1-diayn-select-seed0-past.json"
              ).stat().st_mtime_ns
    run_benchmark(bench, Executor("serial"), quiet=True, report=False)
    assert (tmp_path / "jobs" / "cartpole-position-sparse-v1-diayn-select-seed0-past.json"
            ).stat().st_mtime_ns == before


def test_the_latent_grid_holds_every_distinct_latent_of_the_library():
    from meta.downstream import DownstreamMetaEnv, latent_grid

    skills = skilllib.pretrained().load("pendulum/lts")
    grid = latent_grid(skills)
    n, K = skills.num_skills, skills.K
    assert len(grid) == n + n * (n - 1) // 2 * (K - 1)
    env = DownstreamMetaEnv(skills, "skilllib/PendulumModeSchedule-v1", "latent-flat")
    zs = np.concatenate([env.latent(a)[1] for a in grid])
    # the grid mode's action g is the latent of grid[g]
    on_grid = DownstreamMetaEnv(skills, "skilllib/PendulumModeSchedule-v1", "grid")
    assert on_grid.action_space.n == len(grid)
    np.testing.assert_array_equal(np.concatenate([on_grid.latent(g)[1] for g in
                                                  range(len(grid))]), zs)
    assert len(np.unique(zs.round(6), axis=0)) == len(grid)  # no latent twice
    # every primitive and every z_{i,j,k} of the library, each once (z_{j,i,K-k} = z_{i,j,k})
    for i in range(n):
        for j in range(n):
            for k in range(K + 1):
                z = (1 - k / K) * np.eye(n)[i] + (k / K) * np.eye(n)[j]
                assert np.abs(zs - z).max(axis=1).min() < 1e-6


def test_temporally_extended_exploration_holds_a_random_choice():
    from meta.downstream import DownstreamMetaEnv
    from meta.learners import build_learner, settings_of

    skills = skilllib.pretrained().load("pendulum/lts")

    def runs(explore_hold):
        settings = settings_of("dqn", {"n_envs": 2, "explore_hold": explore_hold,
                                       "learning_starts": 10_000})
        model, env = build_learner("dqn", lambda: DownstreamMetaEnv(
            skills, "skilllib/PendulumModeSchedule-v1", "grid"), 0, settings)
        model._last_obs = env.reset()
        np.random.seed(0)
        actions = np.array([model._sample_action(10_000, n_envs=2)[0] for _ in range(400)])
        env.close()
        # mean length of the runs of one choice, per env
        return np.mean([400 / (1 + np.count_nonzero(np.diff(actions[:, i]))) for i in range(2)])

    assert runs(0) < 1.1  # 58 choices drawn anew each decision
    assert runs(25) > 1.5  # zeta(2) durations up to 25 decisions: a choice is held


class _SpinSchedule(skilllib.downstream.SwitchingTask):
    """A user's task (the tutorial's Pendulum speeds), for the benchmark's keying by rules."""

    env = "pendulum"
    horizon, segment_steps = 400, 200
    targets = (-4.0, -2.0, 2.0, 4.0)
    feature_low, feature_high = (-4.0,), (4.0,)

    def measure(self, obs, target):
        return float(obs[2])

    def dense_reward(self, prev_obs, obs, target):
        return -abs(float(obs[2]) - target) / 4.0

    def segment_succeeded(self, measures, target):
        return abs(float(np.mean(measures[-50:])) - target) <= 1.0


class _SpinScheduleLooser(_SpinSchedule):
    """The same task, its success rule edited in code only."""

    def segment_succeeded(self, measures, target):
        return abs(float(np.mean(measures[-50:])) - target) <= 1.5


def test_a_user_tasks_saved_jobs_are_reused_only_under_the_same_rules(tmp_path, monkeypatch):
    from export.benchmark import Benchmark, _signature, plan_jobs
    from export.benchmark_jobs import save_result, saved_result

    task_id = "testuser/SpinSchedule-v0"

    def planned(entry_point):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # re-registering the same id
            gym.register(id=task_id, entry_point=entry_point)
        bench = Benchmark(out=tmp_path, tasks=[task_id, "PendulumModeSchedule"],
                          methods=["sac", "lts-select", "lts-oracle"], seeds=[0])
        return {(j["task"], j["method"]): j for j in plan_jobs(bench)}

    jobs = planned(_SpinSchedule)
    for job in jobs.values():
        save_result(job["result_path"], _signature(job), {"curve": [], "marker": job["method"]})
    user = [j for (task, _), j in jobs.items() if task == task_id]
    assert len(user) == 3 and all(j["rules"]["data"]["targets"] == [-4.0, -2.0, 2.0, 4.0]
                                  for j in user)
    # a built-in task's jobs are keyed by its id (their signatures as saved before rules were)
    assert not any("rules" in j for (task, _), j in jobs.items() if task != task_id)

    def reused(jobs):
        return {key for key, j in jobs.items() if saved_result(j["result_path"], _signature(j))}

    assert reused(planned(_SpinSchedule)) == set(jobs)
    monkeypatch.setattr(_SpinSchedule, "targets", (-4.0, 4.0))  # a rule's data changed
    again = planned(_SpinSchedule)
    assert reused(again) == {k for k in jobs if k[0] != task_id}
    monkeypatch.undo()
    assert reused(planned(_SpinSchedule)) == set(jobs)
    assert reused(planned(_SpinScheduleLooser)) == {k for k in jobs if k[0] != task_id}
    # a long data attribute (a lookup table) keys the jobs by its digest, not its values
    monkeypatch.setattr(_SpinSchedule, "table", tuple(range(5000)), raising=False)
    (job, *_) = [j for (task, _), j in planned(_SpinSchedule).items() if task == task_id]
    assert set(job["rules"]["data"]) == {"sha256"} and len(json.dumps(job["rules"])) < 2000


class _SpinWithShortcut(_SpinSchedule):
    """The user's task with a shortcut of its own written down."""

    def shortcuts(self, seed=0):
        # an energy pump: torque along the angular velocity, whatever the target
        return {"pump": lambda obs: np.where(obs[:, 2:3] >= 0, 2.0, -2.0).astype(np.float32)}


def test_a_user_tasks_shortcuts_are_its_own_beside_the_generic_ones(tmp_path):
    from export.benchmark import Benchmark, plan_coverage, plan_shortcuts
    from export.benchmark_jobs import shortcut_job
    from skilllib.downstream import success_twin
    from skilllib.downstream.shortcuts import scripted_shortcuts
    from skilllib.errors import InvalidInputError

    task_id = "testuser/SpinScheduleSparse-v0"  # named Sparse, with no dense twin
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gym.register(id=task_id, entry_point=_SpinWithShortcut, kwargs={"sparse": True})
    assert success_twin(task_id) == task_id
    assert success_twin("skilllib/CartPolePositionScheduleSparse-v1") == \
        "skilllib/CartPolePositionSchedule-v1"
    task = gym.make(task_id).unwrapped
    assert set(scripted_shortcuts(task)) == {"random-actions", "constant-low", "constant-zero",
                                             "constant-high", "pump"}
    bench = Benchmark(out=tmp_path, tasks=[task_id], seeds=[0], episodes=3)
    planned = plan_shortcuts(bench, [task_id, "skilllib/CartPolePositionScheduleSparse-v1"])
    assert [j["task"] for j in planned] == ["skilllib/CartPolePositionSchedule-v1", task_id]
    assert "rules" in planned[1] and "rules" not in planned[0]
    found = shortcut_job(planned[1])
    assert set(found["success"]) == set(scripted_shortcuts(task))
    assert all(0.0 <= v <= 1.0 for v in found["success"].values())
    # the coverage of a user task is measured on the task itself, keyed by its rules
    (coverage,) = plan_coverage(bench, [{"task": task_id, "skills": "pendulum/lts@1"}])
    assert coverage["task"] == task_id and "rules" in coverage

    for bad, message in (([], "returned list"), ({"pump": 3}, "'pump' -> 3 is not"),
                         ({"random-actions": lambda obs: obs}, "generic shortcut's already")):
        task.shortcuts = lambda seed=0, bad=bad: bad
        with pytest.raises(InvalidInputError, match=message):
            scripted_shortcuts(task)
    task.close()
