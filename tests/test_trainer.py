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
    metrics = trainer.train()
    assert trainer.num_timesteps == 300
    totals = trainer.objective.totals
    for key in ("train/discriminator_loss", "train/discriminator_accuracy", "train/intrinsic_reward"):
        # one value per gradient step, (300 - 100) / n_envs 2, averaged over all of training
        assert totals.counts[key] == 100, key
        assert metrics[key] == totals.sums[key].item() / 100, key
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
