"""Residual masters: PPO's output centred on the smooth controller's choice (meta.residual)."""

import json

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from meta import SkillMetaEnv, SmoothController, TransitionTask, load_master
from meta.envs import softmax
from meta.residual import ResidualPolicy, SmoothPrior, residual_policy_kwargs
from meta.train import MetaConfig, make_meta_vec_env, train_meta

HOLD, HORIZON, WINDOW = 10, 60, 20


def _smooth_episode(skills, mode, seed):
    """The meta observations of one smooth-controlled episode and the controller's actions."""
    task = TransitionTask(warmup=5, window=WINDOW)
    env = SkillMetaEnv(skills, task, mode, hold=HOLD, horizon=HORIZON)
    controller = SmoothController(mode, skills.num_skills, hold=HOLD, horizon=HORIZON,
                                  window=WINDOW)
    obs, _ = env.reset(seed=seed)
    controller.reset(task)
    observations, actions, done = [], [], False
    while not done:
        action = controller.act(obs)
        observations.append(obs)
        actions.append(action)
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
    return np.stack(observations), np.stack(actions)


@pytest.mark.parametrize("mode", ["path", "weights", "latent"])
def test_the_prior_is_the_smooth_controllers_choice(published, mode):
    _, skills = published
    s = skills["pendulum"]
    prior = SmoothPrior(mode, s.num_skills, 10, HOLD, HORIZON, WINDOW, bias=3.0)
    for seed in (0, 1, 2):
        obs, actions = _smooth_episode(s, mode, seed)
        assert len(obs) == HORIZON // HOLD
        out = prior(torch.from_numpy(obs)).numpy()
        if mode == "weights":  # the same logits the controller emits
            np.testing.assert_allclose(out, actions, atol=1e-6)
        elif mode == "path":
            np.testing.assert_array_equal(out.argmax(-1), actions[:, 0])
            assert set(np.unique(out)) == {0.0, 3.0}
        else:
            n = s.num_skills
            picks = np.stack([out[:, :n].argmax(-1), out[:, n:2 * n].argmax(-1),
                              out[:, 2 * n:].argmax(-1)], -1)
            np.testing.assert_array_equal(picks, actions)


@pytest.mark.parametrize("mode", ["path", "weights"])
def test_an_untrained_residual_master_acts_as_the_smooth_controller(published, mode):
    _, skills = published
    s = skills["pendulum"]
    task = TransitionTask(warmup=5, window=WINDOW)
    config = MetaConfig(mode=mode, n_envs=2, hold=HOLD, horizon=HORIZON)
    model = PPO(ResidualPolicy, make_meta_vec_env(s, task, config), seed=0, device="cpu",
                policy_kwargs=residual_policy_kwargs(mode, s.num_skills, 10, HOLD, HORIZON,
                                                     WINDOW))
    obs, actions = _smooth_episode(s, mode, 3)
    got = model.predict(obs, deterministic=True)[0]
    if mode == "path":
        np.testing.assert_array_equal(got, actions[:, 0])
    else:  # SB3's 0.01-gain head moves the mixture weights by well under 1 %
        assert np.abs(softmax(got) - softmax(actions)).max() < 0.01
        model.policy.action_net.zero_correction()
        np.testing.assert_allclose(model.predict(obs, deterministic=True)[0], actions,
                                   atol=1e-6)
    # and exploring around it: the smooth k is sampled with probability e^3 / (e^3 + 10)
    if mode == "path":
        dist = model.policy.get_distribution(torch.from_numpy(obs))
        p = dist.distribution.probs.detach().numpy()[np.arange(len(obs)), actions[:, 0]]
        np.testing.assert_allclose(p, np.exp(3) / (np.exp(3) + 10), atol=0.01)


def test_a_residual_master_trains_keeps_its_best_and_exports(published, tmp_path):
    lib, skills = published
    s = skills["pendulum"]
    task = TransitionTask(warmup=5, window=WINDOW, reward="ending")
    result = train_meta(s, task, mode="path", residual=True, keep_best=True, steps=192,
                        n_envs=2, n_steps=32, batch_size=32, n_epochs=2, hold=HOLD,
                        horizon=HORIZON, eval_every=64, eval_episodes=2, pool_size=4,
                        out_dir=tmp_path / "m")
    scores = [p["mean_ending_target_posterior"] for p in result.curve]
    assert len(scores) == 4 and result.selected["score"] == max(scores)
    assert result.selected["decisions"] == result.curve[int(np.argmax(scores))]["decisions"]
    fields = json.loads((tmp_path / "m" / "export.json").read_text())
    assert fields["training"]["selected"] == result.selected
    assert fields["training"]["config"]["residual"] is True
    # the kept policy is what the export runs: re-evaluating it gives the selected score
    version = lib.publish(tmp_path / "m", "pendulum/residual-master")
    master = load_master(lib, "pendulum/residual-master", version, s)
    from meta.train import TransitionEvalCallback

    config = MetaConfig(mode="path", steps=192, n_envs=2, hold=HOLD, horizon=HORIZON,
                        eval_episodes=2, pool_size=4)
    again = TransitionEvalCallback(s, task, config, every=64, episodes=2)
    point = again.evaluate(lambda o: master.act_batch(o)[:, 0])
    assert point["mean_ending_target_posterior"] == pytest.approx(result.selected["score"],
                                                                  abs=1e-6)
    # the zip loads back with its prior
    loaded = PPO.load(tmp_path / "m" / "ppo.zip", device="cpu")
    assert isinstance(loaded.policy, ResidualPolicy)
    assert loaded.policy.prior_spec["window"] == WINDOW


@pytest.mark.parametrize("mode", ["path", "weights"])
def test_zero_steps_export_the_smooth_controller_as_a_master(published, tmp_path, mode):
    lib, skills = published
    s = skills["pendulum"]
    task = TransitionTask(warmup=5, window=WINDOW)
    result = train_meta(s, task, mode=mode, residual=True, steps=0, n_envs=2, hold=HOLD,
                        horizon=HORIZON, pool_size=4, out_dir=tmp_path / "m")
    assert result.model.num_timesteps == 0 and result.selected is None
    version = lib.publish(tmp_path / "m", f"pendulum/smooth-{mode}")
    master = load_master(lib, f"pendulum/smooth-{mode}", version, s)
    obs, actions = _smooth_episode(s, mode, 3)
    got = master.act_batch(obs)  # through ONNX: exactly the script's choices
    if mode == "path":
        np.testing.assert_array_equal(got[:, 0], actions[:, 0])
    else:
        np.testing.assert_allclose(got, actions, atol=1e-5)


def test_residual_settings_are_checked(published):
    _, skills = published
    from meta import ExtrinsicTask

    with pytest.raises(ValueError, match="needs a TransitionTask"):
        train_meta(skills["pendulum"], ExtrinsicTask(), mode="weights", residual=True,
                   steps=8, n_envs=1, n_steps=8, batch_size=8)
    with pytest.raises(ValueError, match=r"keep_best.*eval_every"):
        MetaConfig(keep_best=True)
    with pytest.raises(ValueError, match=r"steps must be > 0 \(0 only with residual"):
        MetaConfig(steps=0)
    with pytest.raises(ValueError, match="got -1"):
        MetaConfig(steps=-1, residual=True)
    with pytest.raises(ValueError, match="prior_bias"):
        MetaConfig(prior_bias=0.0)
    with pytest.raises(ValueError, match="unknown mode 'select'"):
        SmoothPrior("select", 4, 10, HOLD, HORIZON, WINDOW)
