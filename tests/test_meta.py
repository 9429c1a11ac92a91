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
from meta.train import train_meta
from skilllib import ManifestError


@pytest.mark.parametrize("env_key", ["pendulum", "cartpole"])
@pytest.mark.parametrize("mode, task", [  # path mode needs a transition (refusal tested below)
    ("latent", TransitionTask), ("path", TransitionTask), ("weights", TransitionTask),
    ("latent", ExtrinsicTask), ("weights", ExtrinsicTask)])
def test_env_checkers(published, env_key, mode, task):
    _, skills = published
    task = task() if task is ExtrinsicTask else task(warmup=10)
    env = SkillMetaEnv(skills[env_key], task, mode, hold=5, horizon=30)
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(SkillMetaEnv(skills[env_key], task, mode, hold=5, horizon=30), warn=False)


def test_hold_and_reward_sum_match_a_hand_rolled_loop(published):
    _, skills = published
    s = skills["pendulum"]
    env = SkillMetaEnv(s, TransitionTask(0, 2, warmup=20), "latent", hold=7, horizon=30)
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
    np.testing.assert_array_equal(obs[3:], [0, 0, 1, 0])
    # 30 base steps of control = 4 holds of 7 and a last one of 2, then truncation
    assert len(results) == 5 and results[-1][3] is True
    for (i, j, k), steps, (meta_obs, reward, _, _, step_info) in zip(actions, [7, 7, 7, 7, 2],
                                                                     results):
        z = s.latent(i) if i == j else s.latent(i, j, k, 10)
        total = 0.0
        for _ in range(steps):
            o, *_ = base.step(s.act(o, z))
            total += float(s.discriminate(o)[2])
        assert step_info["base_steps"] == steps
        assert reward == pytest.approx(total, rel=1e-6, abs=1e-6)
        np.testing.assert_allclose(step_info["latent"], z)
        np.testing.assert_allclose(meta_obs[:3], o)


def test_weights_mode_mixes_primitive_actions(published):
    _, skills = published
    s = skills["pendulum"]
    env = SkillMetaEnv(s, ExtrinsicTask(), "weights", hold=1, horizon=5)
    obs, _ = env.reset(seed=0)
    logits = np.array([2.0, -1.0, 0.5, 0.0], np.float32)
    w = softmax(logits.astype(np.float64))
    expected = w @ s.act(np.repeat(obs[None], 4, 0), np.eye(4, dtype=np.float32))
    np.testing.assert_allclose(env.base_action(obs, "weights", w.astype(np.float32)), expected,
                               atol=1e-6)
    _, reward, _, _, info = env.step(logits)
    np.testing.assert_allclose(info["weights"], w, atol=1e-6)


def test_discrete_weights_argmax_by_default_and_sample_on_request(published):
    _, skills = published
    s = skills["cartpole"]
    env = SkillMetaEnv(s, ExtrinsicTask(), "weights", hold=1, horizon=5)  # the default: argmax
    obs, _ = env.reset(seed=0)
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
    env = SkillMetaEnv(s, TransitionTask(1, 3, warmup=5), "path", hold=5, horizon=20)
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
    result = train_meta(s, TransitionTask(warmup=10), mode=mode, steps=256, n_envs=2,
                        n_steps=64, batch_size=64, n_epochs=2, hold=10, horizon=50,
                        out_dir=tmp_path / mode, eval_every=128, eval_episodes=1)
    assert result.model.num_timesteps >= 256
    evaluations = np.load(tmp_path / mode / "eval" / "evaluations.npz")
    assert evaluations["timesteps"].tolist() == [128, 256]
    version = lib.publish(tmp_path / mode, f"pendulum/master-{mode}")
    master = load_master(lib, f"pendulum/master-{mode}", version, s)
    obs = np.random.default_rng(0).normal(size=(64, 7)).astype(np.float32)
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


def test_same_seed_same_meta_trajectory(published):
    _, skills = published
    runs = []
    for _ in range(2):
        result = train_meta(skills["pendulum"], TransitionTask(warmup=10), steps=128, n_envs=2,
                            n_steps=64, batch_size=64, n_epochs=1, hold=10, horizon=50, seed=4)
        env = SkillMetaEnv(skills["pendulum"], TransitionTask(warmup=10), "latent", hold=10,
                           horizon=50)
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
    env = SkillMetaEnv(s, TransitionTask(0, 1, warmup=0), "weights", hold=2, horizon=10)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0]))
    latent = SkillMetaEnv(s, TransitionTask(0, 1, warmup=0), "latent", hold=2, horizon=10)
    latent.reset(seed=0)
    with pytest.raises(ValueError, match="outside"):
        latent.step(np.array([0, 4, 0]))

    # a meta entry loaded against another skill version is refused
    train_meta(s, TransitionTask(warmup=0), steps=64, n_envs=1, n_steps=64, batch_size=64,
               n_epochs=1, hold=10, horizon=20, out_dir=tmp_path / "m")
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
        return SkillMetaEnv(s, TransitionTask(warmup=15), mode, hold=6, horizon=24)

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
