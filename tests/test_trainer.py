import json

import numpy as np
import pytest
import torch

from skilllib.envs import ENVS
from skilllib.latents import primitive
from skilllib.train.trainer import SkillTrainer


def _params(trainer):
    tensors = [p.detach().clone() for p in trainer.model.policy.parameters()]
    return tensors + [p.detach().clone() for p in trainer.discriminator.parameters()]


@pytest.mark.parametrize("algorithm", ["lts", "diayn"])
@pytest.mark.parametrize("env", sorted(ENVS))
def test_tiny_training_runs(tiny, env, algorithm):
    trainer = SkillTrainer(tiny(env=env, algorithm=algorithm))
    before = _params(trainer)
    trainer.train()
    assert trainer.num_timesteps == 300
    totals = trainer.objective.totals
    for key in ("train/discriminator_loss", "train/discriminator_accuracy", "train/intrinsic_reward"):
        # one value per gradient step, (300 - 100) / n_envs 2, averaged over all of training
        assert totals.counts[key] == 100, key
    changed = [not torch.equal(a, b) for a, b in zip(before, _params(trainer))]
    assert all(changed), "every policy, critic and discriminator tensor should have been trained"
    obs = trainer.env.envs[0].unwrapped.observation_space.sample()[None]
    action = trainer.predict(obs, primitive(1, 4)[None])
    assert trainer.env.action_space.contains(action[0])
    assert trainer.discriminate(obs).shape == (1, 4)


def test_diayn_samples_only_primitives(tiny):
    trainer = SkillTrainer(tiny(algorithm="diayn", p_transition=0.9))
    trainer.train()
    buffer = trainer.model.replay_buffer
    z = buffer.observations[: buffer.pos, :, 3:].reshape(-1, 4)
    assert np.all(z.max(axis=1) == 1)


def test_lts_buffer_holds_transitional_latents(tiny):
    trainer = SkillTrainer(tiny(algorithm="lts", p_transition=1.0, horizon=20, total_steps=200))
    trainer.train()
    buffer = trainer.model.replay_buffer
    z = buffer.observations[: buffer.pos, :, 3:].reshape(-1, 4)
    assert np.all(z.max(axis=1) < 1)
    assert set(np.round(np.unique(z), 4)) == {0.0, 0.25, 0.5, 0.75}


def test_same_seed_same_numbers(tiny):
    runs = []
    for _ in range(2):
        trainer = SkillTrainer(tiny(env="pendulum", seed=7))
        metrics = trainer.train()
        obs = np.linspace(-1, 1, 3 * 5, dtype=np.float32).reshape(5, 3)
        runs.append((metrics, _params(trainer), trainer.predict(obs, np.eye(4, dtype=np.float32)[[0, 1, 2, 3, 0]])))
    (m1, p1, a1), (m2, p2, a2) = runs
    for key in ("train/discriminator_loss", "train/intrinsic_reward"):
        assert m1[key] == m2[key]
    assert all(torch.equal(a, b) for a, b in zip(p1, p2))
    np.testing.assert_array_equal(a1, a2)
    other = SkillTrainer(tiny(env="pendulum", seed=8))
    other.train()
    assert not all(torch.equal(a, b) for a, b in zip(p1, _params(other)))


@pytest.mark.parametrize("env", ["pendulum", "cartpole", "halfcheetah"])
def test_resume_equals_uninterrupted(tiny, tmp_path, env):
    config = tiny(env=env, total_steps=400, relabel_fraction=0.5)
    whole = SkillTrainer(config)
    whole.train()

    first = SkillTrainer(config, run_dir=tmp_path / "run")
    first.train(steps=200)
    assert (tmp_path / "run" / "checkpoint" / "model.pt").is_file()
    del first
    resumed = SkillTrainer.resume(tmp_path / "run")
    assert resumed.num_timesteps == 200
    resumed.train()
    assert resumed.num_timesteps == 400
    for a, b in zip(_params(whole), _params(resumed)):
        torch.testing.assert_close(a, b, atol=1e-6, rtol=1e-5)
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["time/total_timesteps"] == 400


def test_checkpoint_never_needs_pickle(tiny, tmp_path):
    trainer = SkillTrainer(tiny(), run_dir=tmp_path)
    trainer.train()
    torch.load(tmp_path / "checkpoint" / "model.pt", weights_only=True)
    with np.load(tmp_path / "checkpoint" / "buffer.npz", allow_pickle=False) as arrays:
        assert arrays["observations"].shape[0] == 150  # 300 steps over 2 envs


def test_resume_refuses_network_changes(tiny, tmp_path):
    SkillTrainer(tiny(), run_dir=tmp_path).train()
    with pytest.raises(ValueError, match="cannot override hidden"):
        SkillTrainer.resume(tmp_path, hidden=64)


@pytest.mark.parametrize("env", ["pendulum", "cartpole"])
def test_fixed_entropy_coefficient_reaches_sb3_as_a_constant(tiny, env):
    trainer = SkillTrainer(tiny(env=env, ent_coef="0.1"))
    assert trainer.model.ent_coef_optimizer is None and trainer.model.log_ent_coef is None
    assert float(trainer.model.ent_coef_tensor) == pytest.approx(0.1)
    trainer.train()
    assert float(trainer.model.ent_coef_tensor) == pytest.approx(0.1)
    learned = SkillTrainer(tiny(env=env, ent_coef="auto_0.5"))
    assert float(learned.model.log_ent_coef.exp()) == pytest.approx(0.5)


def test_discriminator_dims_and_normalisation_change_what_it_sees(tiny, tmp_path):
    from export import export_trainer
    from skilllib import SkillLibrary

    trainer = SkillTrainer(tiny(env="pendulum", disc_dims=(1, 2), disc_norm="bounds"))
    disc = trainer.discriminator
    # Pendulum's bounds: sin in [-1, 1] (already), angular velocity in [-8, 8]
    np.testing.assert_allclose(disc.shift.numpy(), [0, 0])
    np.testing.assert_allclose(disc.scale.numpy(), [1, 8])
    obs = torch.tensor([[0.3, -0.5, 4.0], [0.9, 0.1, -8.0]])
    torch.testing.assert_close(disc.features(obs), torch.tensor([[-0.5, 0.5], [0.1, -1.0]]))
    trainer.train()
    export_trainer(trainer, tmp_path / "e", evaluate=False)
    lib = SkillLibrary(tmp_path / "lib")
    skills = lib.load("p/dims", lib.publish(tmp_path / "e", "p/dims"))
    assert skills.manifest["discriminator_input_dims"] == [1, 2]
    assert skills.manifest["discriminator_normalisation"]["scale"] == [1.0, 8.0]
    x = np.array([[0.3, -0.5, 4.0], [0.9, 0.1, -8.0]], np.float32)
    with torch.no_grad():
        np.testing.assert_allclose(skills.discriminate(x), disc(torch.as_tensor(x)).numpy(),
                                   atol=1e-5)
    # dim 0 is not seen: changing it changes nothing, through ONNX too
    moved = x.copy()
    moved[:, 0] = -0.7
    np.testing.assert_allclose(skills.discriminate(moved), skills.discriminate(x), atol=1e-6)


def test_warmup_normalisation_is_fitted_on_the_first_gradient_step(tiny):
    trainer = SkillTrainer(tiny(env="pendulum", disc_norm="warmup"))
    assert not bool(trainer.discriminator.normalised)
    trainer.train()
    disc, buffer = trainer.discriminator, trainer.model.replay_buffer
    assert bool(disc.normalised)
    # fitted on what the buffer held at the first update: 51 rounds of 2 envs (SB3 trains
    # once num_timesteps exceeds learning_starts = 100)
    states = buffer.next_observations[:51, :, :3].reshape(-1, 3).astype(np.float64)
    np.testing.assert_allclose(disc.shift.numpy(), states.mean(axis=0), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(disc.scale.numpy(), np.maximum(states.std(axis=0), 1e-3),
                               rtol=1e-5)


@pytest.mark.parametrize("field, value, needle", [
    ("ent_coef", "-1", "ent_coef"), ("ent_coef", "hot", "ent_coef"),
    ("ent_coef", "auto_0", "ent_coef"), ("disc_norm", "zscore", "disc_norm"),
    ("disc_dims", (1, 1), "distinct"), ("disc_noise", -0.5, "disc_noise"),
    ("disc_noise", float("inf"), "disc_noise"), ("reward_scale", 0.0, "reward_scale"),
    ("reward_scale", float("nan"), "reward_scale"), ("disc_still", -0.01, "disc_still"),
    ("disc_still", float("nan"), "disc_still"), ("disc_still_penalty", -1.0, "disc_still_penalty"),
    ("disc_still_steps", 0, "disc_still_steps"), ("disc_still_steps", 1.5, "disc_still_steps"),
    ("deterministic_envs", 2, "deterministic_envs"), ("deterministic_envs", -1, "deterministic_envs"),
    ("deterministic_envs", True, "deterministic_envs"), ("disc_mixup", -0.2, "disc_mixup"),
    ("disc_mixup", float("inf"), "disc_mixup"), ("disc_noise_ramp", 1.5, "disc_noise_ramp"),
    ("disc_noise_ramp", -0.1, "disc_noise_ramp"), ("disc_noise_ramp", float("nan"),
                                                   "disc_noise_ramp"),
])
def test_bad_new_config_fields(tiny, field, value, needle):
    with pytest.raises(ValueError, match=needle):
        tiny(**{field: value})


def test_disc_dims_outside_the_observation_are_refused(tiny):
    from skilllib import EnvSpecError

    # refused by the config itself, before any trainer or folder exists
    with pytest.raises(EnvSpecError, match=r"discriminator dims \[0, 5\] must be distinct "
                                           r"observation dims in \[0, 2\]"):
        tiny(env="pendulum", disc_dims=(0, 5))


def _resumes_exactly_and_changes_training(tiny, tmp_path, **option) -> SkillTrainer:
    """Train 400 steps with ``option`` whole and as 200 + a resumed 200 (the same parameters),
    and check the option changes training; returns the resumed trainer."""
    config = tiny(env="pendulum", total_steps=400, **option)
    whole = SkillTrainer(config)
    whole.train()
    first = SkillTrainer(config, run_dir=tmp_path / "run")
    first.train(steps=200)
    resumed = SkillTrainer.resume(tmp_path / "run")
    resumed.train()
    for a, b in zip(_params(whole), _params(resumed)):
        torch.testing.assert_close(a, b, atol=1e-6, rtol=1e-5)
    plain = SkillTrainer(tiny(env="pendulum", total_steps=400))
    plain.train()
    assert not all(torch.equal(a, b) for a, b in zip(_params(whole), _params(plain)))
    return resumed


def test_discriminator_input_noise_resumes_exactly_and_changes_training(tiny, tmp_path):
    _resumes_exactly_and_changes_training(tiny, tmp_path, disc_noise=0.3)


def test_noise_ramp_rises_linearly_resumes_exactly_and_differs_from_constant_noise(tiny, tmp_path):
    with pytest.raises(ValueError, match=r"disc_noise_ramp 0\.5 ramps disc_noise, which is 0"):
        tiny(disc_noise_ramp=0.5)
    resumed = _resumes_exactly_and_changes_training(tiny, tmp_path, disc_noise=0.3,
                                                    disc_noise_ramp=0.5)
    assert resumed.num_timesteps == 400 and resumed._noise_ramp() == 1.0
    ramped = SkillTrainer(tiny(env="pendulum", total_steps=400, disc_noise=0.3,
                               disc_noise_ramp=0.5))
    assert ramped._noise_ramp() == 0.0
    ramped.train(steps=100)
    assert ramped._noise_ramp() == pytest.approx(0.5)
    ramped.train()
    constant = SkillTrainer(tiny(env="pendulum", total_steps=400, disc_noise=0.3))
    constant.train()
    assert not all(torch.equal(a, b) for a, b in zip(_params(ramped), _params(constant)))


def test_discriminator_mixup_resumes_exactly_and_changes_training(tiny, tmp_path):
    resumed = _resumes_exactly_and_changes_training(tiny, tmp_path, disc_mixup=0.4)
    assert resumed.objective.mixup == 0.4


def test_disc_mixup_with_primitive_only_is_refused(tiny):
    with pytest.raises(ValueError, match="disc_primitive_only"):
        tiny(disc_mixup=0.4, disc_primitive_only=True)


def test_training_without_tensorboard_leaves_no_sb3_folder_in_tmp(tiny, tmp_path, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    SkillTrainer(tiny(env="pendulum", tensorboard=False)).train()
    assert not list(tmp_path.glob("SB3-*"))


def test_reward_scale_and_noise_reach_the_objective(tiny):
    trainer = SkillTrainer(tiny(env="cartpole", reward_scale=3.0, disc_noise=0.2))
    assert trainer.objective.reward_scale == 3.0 and trainer.objective.input_noise == 0.2


def test_disc_still_reaches_the_objective_and_logs_the_still_share(tiny):
    trainer = SkillTrainer(tiny(env="pendulum", total_steps=400, disc_still=0.05,
                                disc_still_penalty=0.5, disc_still_steps=4))
    assert trainer.objective.still_below == 0.05 and trainer.objective.still_penalty == 0.5
    assert trainer.objective.still_steps == 4
    trainer.train()
    share = trainer.objective.totals.means()["train/still_share"]
    assert 0.0 <= share <= 1.0
    # a threshold every transition stays under makes every transition still, and one that no
    # transition stays under none
    for still, expected in ((1e9, 1.0), (1e-12, 0.0)):
        trainer = SkillTrainer(tiny(disc_still=still, disc_still_penalty=0.5))
        trainer.train()
        assert trainer.objective.totals.means()["train/still_share"] == expected


@pytest.mark.parametrize("env", ["pendulum", "cartpole"])
def test_deterministic_envs_act_with_the_policys_deterministic_action(tiny, env):
    trainer = SkillTrainer(tiny(env=env, deterministic_envs=1, total_steps=200))
    model = trainer.model
    assert model.deterministic_envs == 1
    trainer.train()  # past learning_starts
    model._last_obs = np.concatenate(
        [np.stack([trainer.env.envs[0].unwrapped.observation_space.sample() for _ in range(2)]),
         np.eye(4, dtype=np.float32)[[1, 2]]], axis=1).astype(np.float32)
    state = torch.get_rng_state()
    action, buffer_action = model._sample_action(model.learning_starts, None, 2)
    chosen, _ = model.policy.predict(model._last_obs[:1], deterministic=True)
    np.testing.assert_array_equal(action[:1], chosen)
    if env == "pendulum":
        np.testing.assert_array_equal(buffer_action[:1], model.policy.scale_action(chosen))
    else:
        np.testing.assert_array_equal(buffer_action, action)
    # the other env samples, drawing what it draws without the option
    torch.set_rng_state(state)
    model.deterministic_envs = 0
    sampled, sampled_buffer = model._sample_action(model.learning_starts, None, 2)
    np.testing.assert_array_equal(action[1:], sampled[1:])
    np.testing.assert_array_equal(buffer_action[1:], sampled_buffer[1:])
    # before learning starts every env acts at random, as SB3's
    model.deterministic_envs = 1
    model.action_space.seed(3)
    warm = model._sample_action(10 ** 9, None, 2)
    model.action_space.seed(3)
    model.deterministic_envs = 0
    np.testing.assert_array_equal(warm[0], model._sample_action(10 ** 9, None, 2)[0])


def test_deterministic_envs_resume_exactly_and_change_training(tiny, tmp_path):
    resumed = _resumes_exactly_and_changes_training(tiny, tmp_path, deterministic_envs=1)
    assert resumed.model.deterministic_envs == 1


def test_skill_vec_env_steps_exactly_as_sb3s_dummy_vec_env(tiny):
    from stable_baselines3.common.vec_env import DummyVecEnv

    from skilllib.train.trainer import SkillVecEnv, make_skill_vec_env

    config = tiny(env="cartpole", horizon=30)  # falls and time limits: resets inside step
    ours, sb3 = make_skill_vec_env(config), make_skill_vec_env(config, DummyVecEnv)
    assert type(ours) is SkillVecEnv
    for env in (ours, sb3):
        env.seed(5)
    np.testing.assert_array_equal(ours.reset(), sb3.reset())
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(80):
        actions = rng.integers(0, 2, size=config.n_envs)
        a, b = ours.step(actions), sb3.step(actions)
        for x, y in zip(a[:3], b[:3]):
            np.testing.assert_array_equal(x, y)
        for info_a, info_b in zip(a[3], b[3]):
            assert info_a.keys() == info_b.keys()
            if "terminal_observation" in info_a:
                ended += 1
                np.testing.assert_array_equal(info_a["terminal_observation"],
                                              info_b["terminal_observation"])
    assert ended > 0
