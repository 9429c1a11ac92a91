import json

import numpy as np
import pytest
from gymnasium import spaces as gym_spaces
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from meta import (
    ExtrinsicTask,
    RandomController,
    SkillMetaEnv,
    SmoothController,
    TransitionTask,
    load_master,
    weights_to_logits,
)
from meta.envs import softmax
from meta.tasks import LOG_FLOOR
from meta.train import train_meta
from skilllib import ManifestError


@pytest.mark.parametrize("env_key", ["pendulum", "cartpole"])
@pytest.mark.parametrize("mode, task", [  # path mode needs a transition (refusal tested below)
    ("latent", TransitionTask), ("path", TransitionTask), ("weights", TransitionTask),
    ("latent", ExtrinsicTask), ("weights", ExtrinsicTask)])
def test_env_checkers(published, env_key, mode, task):
    _, skills = published
    task = task() if task is ExtrinsicTask else task(warmup=10, window=10)
    env = SkillMetaEnv(skills[env_key], task, mode, hold=5, horizon=30)
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(SkillMetaEnv(skills[env_key], task, mode, hold=5, horizon=30), warn=False)


def test_hold_and_reward_sum_match_a_hand_rolled_loop(published):
    _, skills = published
    s = skills["pendulum"]
    env = SkillMetaEnv(s, TransitionTask(0, 2, warmup=20, reward="episode", arrive=False),
                       "latent", hold=7, horizon=30)
    obs, info = env.reset(seed=5)
    actions = [(0, 2, 3), (1, 1, 0), (2, 3, 10), (3, 0, 7), (0, 2, 5)]
    results = []
    for a in actions:
        results.append(env.step(np.array(a)))
        if results[-1][2] or results[-1][3]:
            break

    base = s.make_env(max_episode_steps=50)
    o, _ = base.reset(seed=info["base_seed"])
    for _ in range(20):
        o, *_ = base.step(s.act(o, s.latent(0)))
    np.testing.assert_allclose(obs[:3], o)
    # the goal: one-hots of start 0 and target 2, then the share of the horizon elapsed
    np.testing.assert_array_equal(obs[3:], [1, 0, 0, 0, 0, 0, 1, 0, 0])
    # 30 base steps of control = 4 holds of 7 and a last one of 2, then truncation
    assert len(results) == 5 and results[-1][3] is True
    elapsed = 0
    for (i, j, k), steps, (meta_obs, reward, _, _, step_info) in zip(actions, [7, 7, 7, 7, 2],
                                                                     results):
        z = s.latent(i) if i == j else s.latent(i, j, k, 10)
        total = 0.0
        for _ in range(steps):
            o, *_ = base.step(s.act(o, z))
            total += max(float(s.discriminate(o)[2]), LOG_FLOOR)
        elapsed += steps
        assert meta_obs[-1] == pytest.approx(elapsed / 30)
        assert step_info["base_steps"] == steps
        assert reward == pytest.approx(total, rel=1e-6, abs=1e-6)
        np.testing.assert_allclose(step_info["latent"], z)
        np.testing.assert_allclose(meta_obs[:3], o)


def test_weights_mode_mixes_primitive_actions(published):
    _, skills = published
    s = skills["pendulum"]
    env = SkillMetaEnv(s, ExtrinsicTask(), "weights", hold=1, horizon=5)
    obs = env.reset(seed=0)[0][:-1]  # the base observation (then the elapsed share)
    logits = np.array([2.0, -1.0, 0.5, 0.0], np.float32)
    w = softmax(logits.astype(np.float64))
    expected = w @ s.act(np.repeat(obs[None], 4, 0), np.eye(4, dtype=np.float32))
    np.testing.assert_allclose(env.base_action(obs, "weights", w.astype(np.float32)), expected,
                               atol=1e-6)
    _, _reward, _, _, info = env.step(logits)
    np.testing.assert_allclose(info["weights"], w, atol=1e-6)


def test_discrete_weights_argmax_by_default_and_sample_on_request(published):
    _, skills = published
    s = skills["cartpole"]
    env = SkillMetaEnv(s, ExtrinsicTask(), "weights", hold=1, horizon=5)  # the default: argmax
    obs = env.reset(seed=0)[0][:-1]
    w = np.array([0.1, 0.2, 0.3, 0.4], np.float32)
    probs = w @ s.action_probs(np.repeat(obs[None], 4, 0), np.eye(4, dtype=np.float32))
    assert env.discrete_mixture == "argmax"
    assert {env.base_action(obs, "weights", w) for _ in range(50)} == {int(np.argmax(probs))}
    sampler = SkillMetaEnv(s, ExtrinsicTask(), "weights", hold=1, horizon=5,
                           discrete_mixture="sample")
    sampler.reset(seed=0)
    draws = [sampler.base_action(obs, "weights", w) for _ in range(4000)]
    assert np.mean(draws) == pytest.approx(probs[1], abs=0.03)


def test_smooth_schedules_value_by_value():
    latent = SmoothController("latent", 4, K=10, hold=50, horizon=500, window=100)
    latent.reset(TransitionTask(1, 3))
    ks = [latent.act(np.zeros(7))[2] for _ in range(10)]
    assert ks == [1, 2, 3, 4, 6, 7, 8, 9, 10, 10]
    latent.reset(TransitionTask(1, 3))
    assert latent.act(np.zeros(7))[:2].tolist() == [1, 3]

    weights = SmoothController("weights", 4, K=10, hold=50, horizon=500, window=100)
    weights.reset(TransitionTask(1, 3))
    ws = [softmax(weights.act(np.zeros(7)).astype(np.float64)) for _ in range(10)]
    on_target = [w[3] for w in ws]
    np.testing.assert_allclose(on_target, [1 / 9, 2 / 9, 3 / 9, 4 / 9, 5 / 9, 6 / 9, 7 / 9, 8 / 9,
                                           1, 1], atol=1e-5)
    np.testing.assert_allclose([w[1] for w in ws], 1 - np.array(on_target), atol=1e-5)
    np.testing.assert_allclose(softmax(weights_to_logits(np.array([0.2, 0.8, 0, 0]))),
                               [0.2, 0.8, 0, 0], atol=1e-5)


@pytest.mark.parametrize("hold, horizon, window", [(50, 500, 100), (30, 500, 100), (10, 60, 20),
                                                  (7, 100, 30)])
def test_both_smooth_schedules_reach_the_target_at_the_same_step_before_the_window(
        hold, horizon, window):
    latent = SmoothController("latent", 4, K=10, hold=hold, horizon=horizon, window=window)
    weights = SmoothController("weights", 4, K=10, hold=hold, horizon=horizon, window=window)
    decisions = -(-horizon // hold)
    ks = [latent.schedule(m)[0] for m in range(decisions)]
    on = [weights.schedule(m)[1] for m in range(decisions)]
    first_k, first_w = ks.index(10), on.index(1.0)
    assert first_k == first_w == latent.ramp_decisions
    assert latent.target_step == first_k * hold <= horizon - window
    assert all(1 <= k <= 9 for k in ks[:first_k])  # transitional latents only, in order
    assert ks[:first_k] == sorted(ks[:first_k]) and all(k == 10 for k in ks[first_k:])


def test_random_controller_is_seeded():
    a = RandomController("weights", 4, seed=3)
    b = RandomController("weights", 4, seed=3)
    np.testing.assert_array_equal([a.act(None) for _ in range(5)], [b.act(None) for _ in range(5)])
    c = RandomController("latent", 4, K=10, seed=0)
    c.reset(TransitionTask(2, 0))
    acts = np.array([c.act(None) for _ in range(200)])
    # transitional latents only: never k = 0 (ω_i) or k = K (ω_j)
    assert set(acts[:, 0]) == {2} and set(acts[:, 1]) == {0} and set(acts[:, 2]) == set(range(1, 10))


def test_path_mode_walks_the_episodes_start_target_path(published):
    _, skills = published
    s = skills["pendulum"]
    env = SkillMetaEnv(s, TransitionTask(1, 3, warmup=5, window=10), "path", hold=5,
                       horizon=20)
    assert env.action_space == gym_spaces.Discrete(11)
    env.reset(seed=0)
    for k in (0, 4, 10):
        kind, z = env.decode(k)
        assert kind == "latent"
        np.testing.assert_allclose(z, s.latent(1, 3, k, 10))
    np.testing.assert_allclose(env.decode(np.array([7]))[1], s.latent(1, 3, 7, 10))
    with pytest.raises(ValueError, match="one integer k in \\[0, 10\\]"):
        env.decode(11)
    with pytest.raises(ValueError, match="needs a TransitionTask"):
        SkillMetaEnv(s, ExtrinsicTask(), "path")
    random = RandomController("path", 4, K=10, seed=0)
    random.reset(TransitionTask(1, 3))
    assert {int(random.act(None)[0]) for _ in range(300)} == set(range(1, 10))
    smooth = SmoothController("path", 4, K=10, hold=50, horizon=500, window=100)
    smooth.reset(TransitionTask(1, 3))
    assert [int(smooth.act(None)[0]) for _ in range(10)] == [1, 2, 3, 4, 6, 7, 8, 9, 10, 10]


@pytest.mark.parametrize("mode", ["latent", "path", "weights"])
def test_ppo_trains_and_onnx_matches_predict(published, tmp_path, mode):
    lib, skills = published
    s = skills["pendulum"]
    result = train_meta(s, TransitionTask(warmup=10, window=20, reward="ending"), mode=mode,
                        steps=256, n_envs=2,
                        n_steps=64, batch_size=64, n_epochs=2, hold=10, horizon=50,
                        out_dir=tmp_path / mode, eval_every=128, eval_episodes=2, pool_size=4)
    assert result.model.num_timesteps == 256  # two whole rollouts of 64 decisions x 2 envs
    curve = json.loads((tmp_path / mode / "eval" / "curve.json").read_text())
    assert [p["decisions"] for p in curve] == [0, 128, 256] == [p["decisions"]
                                                               for p in result.curve]
    assert (tmp_path / mode / "pool.npz").is_file()
    version = lib.publish(tmp_path / mode, f"pendulum/master-{mode}")
    master = load_master(lib, f"pendulum/master-{mode}", version, s)
    # the evaluator gives the same figures for the trained model and for its ONNX export (the
    # same decisions on the same held-out episodes), and they are the task's: a floored log q
    from meta.train import MetaConfig, TransitionEvalCallback

    config = MetaConfig(mode=mode, steps=256, n_envs=2, n_steps=64, batch_size=64, n_epochs=2,
                        hold=10, horizon=50, eval_every=128, eval_episodes=2, pool_size=4)
    again = TransitionEvalCallback(s, TransitionTask(warmup=10, window=20, reward="ending"),
                                   config, every=128, episodes=2)
    torch_point = again.evaluate(lambda o: result.model.predict(o, deterministic=True)[0])
    onnx_point = again.evaluate(lambda o: master.act_batch(o).reshape(
        result.model.predict(o, deterministic=True)[0].shape))
    for key in ("mean_reward", "mean_final_target_posterior", "mean_ending_target_posterior"):
        assert onnx_point[key] == pytest.approx(torch_point[key], rel=1e-5, abs=1e-5), key
    obs = np.random.default_rng(0).normal(size=(64, 12)).astype(np.float32)
    want = result.model.predict(obs, deterministic=True)[0]
    got = master.act_batch(obs)
    if mode == "latent":
        np.testing.assert_array_equal(got, want)
    elif mode == "path":
        assert got.shape == (64, 1)
        np.testing.assert_array_equal(got[:, 0], want)
        # Table 1 runs a path-mode master in path mode
        from evaluation.transition import TrialConfig, make_chunks, run_trial_chunk

        config = TrialConfig(n_trials=2, warmup=10, horizon=50, window=20, hold=10,
                             reference_episodes=2)
        chunk = next(c for c in make_chunks(str(lib.root), (s.name, s.version), "lts",
                                            (f"pendulum/master-{mode}", version), 4, config)
                     if c["controller"] == "master")
        records = run_trial_chunk(chunk)
        assert len(records) == 2 and all(r["base_steps"] == 50 for r in records)
    else:
        np.testing.assert_allclose(got, want, atol=1e-5)
    manifest = lib.manifest(f"pendulum/master-{mode}", version)
    assert manifest["skills"]["name"] == "pendulum/lts" and manifest["mode"] == mode
    assert manifest["observation"] == ["base", "goal", "elapsed"]
    assert manifest["task"]["reward"] == "ending" and manifest["task"]["arrive"]
    assert manifest["training"]["pool_sizes"] == [4] * 4


def test_same_seed_same_meta_trajectory(published):
    _, skills = published
    runs = []
    for _ in range(2):
        result = train_meta(skills["pendulum"], TransitionTask(warmup=10, window=20), steps=128,
                            n_envs=2, n_steps=64, batch_size=64, n_epochs=1, hold=10, horizon=50,
                            seed=4, pool_size=3)
        env = SkillMetaEnv(skills["pendulum"], TransitionTask(warmup=10, window=20), "latent",
                           hold=10, horizon=50)
        obs, _ = env.reset(seed=9)
        trajectory = []
        for _ in range(5):
            action = result.model.predict(obs, deterministic=True)[0]
            obs, reward, *_ = env.step(action)
            trajectory.append((action.tolist(), reward, obs.tolist()))
        runs.append(trajectory)
    assert runs[0] == runs[1]


def test_bad_input(published, tmp_path):
    lib, skills = published
    s = skills["pendulum"]
    with pytest.raises(ValueError, match="hold must be"):
        SkillMetaEnv(s, TransitionTask(0, 1), hold=0)
    with pytest.raises(ValueError, match="target=7 is out of range"):
        SkillMetaEnv(s, TransitionTask(0, 7))
    with pytest.raises(ValueError, match="start and target must differ"):
        TransitionTask(2, 2)
    with pytest.raises(ValueError, match="unknown mode"):
        SkillMetaEnv(s, TransitionTask(0, 1), mode="options")
    with pytest.raises(ValueError, match="ending window=100 is longer than the horizon=50"):
        SkillMetaEnv(s, TransitionTask(0, 1), horizon=50)
    with pytest.raises(ValueError, match="unknown transition reward 'final'"):
        TransitionTask(0, 1, reward="final")
    env = SkillMetaEnv(s, TransitionTask(0, 1, warmup=0, window=4), "weights", hold=2, horizon=10)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0]))
    latent = SkillMetaEnv(s, TransitionTask(0, 1, warmup=0, window=4), "latent", hold=2,
                          horizon=10)
    latent.reset(seed=0)
    with pytest.raises(ValueError, match="outside"):
        latent.step(np.array([0, 4, 0]))

    # a meta entry loaded against another skill version is refused
    train_meta(s, TransitionTask(warmup=0, window=10), steps=64, n_envs=1, n_steps=64,
               batch_size=64, n_epochs=1, hold=10, horizon=20, out_dir=tmp_path / "m")
    version = lib.publish(tmp_path / "m", "pendulum/master-check")
    with pytest.raises(ManifestError, match="trained on skills pendulum/lts@1, not cartpole/lts@1"):
        load_master(lib, "pendulum/master-check", version, skills["cartpole"])
    with pytest.raises(ManifestError, match="is a meta entry"):
        lib.load("pendulum/master-check", version)


@pytest.mark.parametrize("env_key, mode", [("pendulum", "latent"), ("pendulum", "weights"),
                                           ("cartpole", "weights"), ("cartpole", "latent")])
def test_lockstep_vec_env_matches_one_env_at_a_time(published, env_key, mode):
    from meta.vec_env import SkillMetaVecEnv

    _, skills = published
    s = skills[env_key]

    def make():
        return SkillMetaEnv(s, TransitionTask(warmup=15, window=12), mode, hold=6, horizon=24)

    vec = SkillMetaVecEnv([make() for _ in range(3)])
    vec.seed(11)
    singles = [make() for _ in range(3)]
    obs_v = vec.reset()
    obs_s = np.stack([env.reset(seed=11 + i)[0] for i, env in enumerate(singles)])
    np.testing.assert_allclose(obs_v, obs_s, atol=1e-5)
    for _ in range(9):  # more than one episode: auto-reset is exercised
        actions = np.stack([vec.action_space.sample() for _ in range(3)])
        obs_v, rew_v, done_v, info_v = vec.step(actions)
        for i, env in enumerate(singles):
            o, r, terminated, truncated, info = env.step(actions[i])
            assert info_v[i]["base_steps"] == info["base_steps"]
            assert rew_v[i] == pytest.approx(r, rel=1e-4, abs=1e-4)
            assert done_v[i] == (terminated or truncated)
            if done_v[i]:
                np.testing.assert_allclose(info_v[i]["terminal_observation"], o, atol=1e-4)
                assert info_v[i]["TimeLimit.truncated"] == (truncated and not terminated)
                o, _ = env.reset()
            np.testing.assert_allclose(obs_v[i], o, atol=1e-4)


def test_path_mode_observes_start_target_and_time(published):
    _, skills = published
    s = skills["pendulum"]
    env = SkillMetaEnv(s, TransitionTask(warmup=5, window=10), "path", hold=5, horizon=20)
    assert env.observation_space.shape == (3 + 4 + 4 + 1,)
    for seed in range(6):
        obs, info = env.reset(seed=seed)
        start, target = info["start"], info["target"]
        assert start != target
        goal = np.zeros(8)
        goal[start], goal[4 + target] = 1, 1
        np.testing.assert_array_equal(obs[3:11], goal)
        assert obs[-1] == 0.0
        shares = [env.step(10)[0][-1] for _ in range(4)]
        np.testing.assert_allclose(shares, [0.25, 0.5, 0.75, 1.0])


def test_ending_window_reward_by_hand(published):
    _, skills = published
    s = skills["pendulum"]
    env = SkillMetaEnv(s, TransitionTask(1, 3, warmup=4, window=10, reward="ending"), "path",
                       hold=7, horizon=30)
    _, info = env.reset(seed=2)
    base = s.make_env(max_episode_steps=40)
    o, _ = base.reset(seed=info["base_seed"])
    for _ in range(4):
        o, *_ = base.step(s.act(o, s.latent(1)))
    step = 0
    for k, steps in zip((3, 6, 9, 10, 10), (7, 7, 7, 7, 2)):
        _, reward, _, _, _ = env.step(k)
        want = 0.0
        for _ in range(steps):
            o, *_ = base.step(s.act(o, s.latent(1, 3, k, 10)))
            if step >= 20:  # the last 10 of the 30 control steps are paid, nothing before
                want += max(float(s.discriminate(o)[3]), LOG_FLOOR)
            step += 1
        assert reward == pytest.approx(want, rel=1e-6, abs=1e-9)
        if step <= 20:
            assert reward == 0.0


def test_an_episode_that_falls_is_paid_the_floor_for_its_unlived_window():
    task = TransitionTask(0, 1, window=100, reward="ending")
    assert task.paid(np.arange(395, 405), 500).tolist() == [False] * 5 + [True] * 5
    assert task.unlived_reward(500, 500) == 0.0
    assert task.unlived_reward(450, 500) == pytest.approx(50 * LOG_FLOOR)
    assert task.unlived_reward(120, 500) == pytest.approx(100 * LOG_FLOOR)
    episode = TransitionTask(0, 1)  # the default: every control step is paid
    assert episode.unlived_reward(120, 500) == pytest.approx(380 * LOG_FLOOR)


def test_cartpole_fall_ends_with_the_unlived_penalty(published):
    _, skills = published
    s = skills["cartpole"]
    env = SkillMetaEnv(s, TransitionTask(0, 1, warmup=0, window=100, reward="ending"), "latent",
                       hold=10, horizon=400)
    env.reset(seed=0)
    lived = 0
    for _ in range(40):
        _, reward, terminated, truncated, info = env.step(np.array([0, 1, 5]))
        lived += info["base_steps"]
        if terminated or truncated:
            break
    assert terminated and lived < 300  # the tiny skills drop the pole long before the window
    assert reward == pytest.approx(100 * LOG_FLOOR)


def test_pooled_reset_puts_the_env_in_the_stored_state(published):
    from meta.pool import WarmStartPool
    from skilllib.envs import get_sim_state

    _, skills = published
    s = skills["pendulum"]
    pool = WarmStartPool.build(s, warmup=15, size=3, seed=100)
    assert pool.sizes() == [3, 3, 3, 3] and pool.skills == s.label
    # each pooled state is what the real warmup from its seed ends in
    base = s.make_env(max_episode_steps=16)
    for start in range(4):
        for row in range(3):
            o, _ = base.reset(seed=100 + 3 * start + row)
            for _ in range(15):
                o, *_ = base.step(s.act(o, s.latent(start)))
            np.testing.assert_array_equal(get_sim_state(base), pool.states[start][row])
            np.testing.assert_array_equal(o.astype(np.float32), pool.observations[start][row])
    env = SkillMetaEnv(s, TransitionTask(warmup=15, window=10), "path", hold=5, horizon=20,
                       pool=pool)
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        assert info["pooled"] and info["warmup_steps"] == 0
        state = get_sim_state(env.base)
        rows = np.flatnonzero((pool.states[info["start"]] == state).all(axis=1))
        assert rows.size == 1
        np.testing.assert_array_equal(obs[:3], pool.observations[info["start"]][rows[0]])
    with pytest.raises(ValueError, match="15-step warmups of pendulum/lts@1; this env runs 10"):
        SkillMetaEnv(s, TransitionTask(warmup=10, window=10), "path", horizon=20, pool=pool)


def test_pool_round_trips_through_npz(published, tmp_path):
    from meta.pool import WarmStartPool

    _, skills = published
    pool = WarmStartPool.build(skills["cartpole"], warmup=5, size=2, seed=3)
    pool.save(tmp_path / "pool.npz")
    again = WarmStartPool.load(tmp_path / "pool.npz")
    assert again.skills == pool.skills and again.warmup == 5
    for a, b in zip(pool.states + pool.observations, again.states + again.observations):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("mode", ["path", "weights"])
def test_pooled_lockstep_vec_env_matches_one_env_at_a_time(published, mode):
    from meta.pool import WarmStartPool
    from meta.vec_env import SkillMetaVecEnv

    _, skills = published
    s = skills["pendulum"]
    pool = WarmStartPool.build(s, warmup=15, size=4, seed=7)

    def make():
        return SkillMetaEnv(s, TransitionTask(warmup=15, window=12), mode, hold=6, horizon=24,
                            pool=pool)

    vec = SkillMetaVecEnv([make() for _ in range(3)])
    vec.seed(11)
    singles = [make() for _ in range(3)]
    np.testing.assert_allclose(vec.reset(), np.stack([e.reset(seed=11 + i)[0]
                                                      for i, e in enumerate(singles)]), atol=1e-5)
    assert all(info["pooled"] for info in vec.reset_infos)
    for _ in range(9):
        actions = np.stack([vec.action_space.sample() for _ in range(3)])
        obs_v, rew_v, _, _ = vec.step(actions)
        for i, env in enumerate(singles):
            o, r, terminated, truncated, _ = env.step(actions[i])
            assert rew_v[i] == pytest.approx(r, rel=1e-4, abs=1e-4)
            if terminated or truncated:
                o, _ = env.reset()
            np.testing.assert_allclose(obs_v[i], o, atol=1e-4)


def test_ppo_on_a_tiny_budget_beats_a_random_policy_on_the_ending_reward():
    from meta.train import MetaConfig, TransitionEvalCallback
    from skilllib import pretrained

    skills = pretrained().load("pendulum/lts")  # a real library: its transitions can be learnt
    # the ending reward, and the window's decisions are the policy's to learn too
    task = TransitionTask(reward="ending", arrive=False)
    result = train_meta(skills, task, mode="path", steps=3000, seed=0, eval_every=3000,
                        eval_episodes=16)
    trained = result.curve[-1]
    judge = TransitionEvalCallback(skills, task, MetaConfig(mode="path"), 1, 16)
    rng = np.random.default_rng(0)
    uniform = judge.evaluate(act=lambda obs: rng.integers(0, 11, size=len(obs)))
    # the ending reward is log q(target) summed over 100 steps: at least 30 nats better, and
    # the target's final posterior higher too
    assert trained["mean_reward"] > uniform["mean_reward"] + 30
    assert trained["mean_final_target_posterior"] > uniform["mean_final_target_posterior"] + 0.1


@pytest.mark.parametrize("mode", ["path", "weights"])
def test_arrive_runs_the_target_primitive_through_the_ending_window(published, mode):
    _, skills = published
    s = skills["pendulum"]
    action = 3 if mode == "path" else np.array([3.0, 0.0, -1.0, 2.0], np.float32)
    for arrive in (True, False):
        env = SkillMetaEnv(s, TransitionTask(1, 2, warmup=0, window=10, arrive=arrive), mode,
                           hold=5, horizon=20)
        env.reset(seed=0)
        used = [env.step(action)[4][ "latent" if mode == "path" else "weights"]
                for _ in range(4)]
        chosen = env.decode(action)[1]
        target = s.latent(2) if mode == "path" else np.eye(4)[2]
        for step, value in enumerate(used):
            # decisions at control steps 0 and 5 are the controller's; 10 and 15 lie in the window
            want = target if arrive and step >= 2 else chosen
            np.testing.assert_allclose(value, want, atol=1e-6)


def test_meta_training_without_a_folder_leaves_no_sb3_folder_in_tmp(published, tmp_path,
                                                                   monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    train_meta(published[1]["pendulum"], TransitionTask(warmup=0, window=10), steps=64,
               n_envs=1, n_steps=64, batch_size=64, n_epochs=1, hold=10, horizon=20)
    assert not list(tmp_path.glob("SB3-*"))
