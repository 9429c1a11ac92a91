import json
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from export import check_parity
from export.skills import _example, _graphs
from skilllib.envs import ENVS


@pytest.mark.parametrize("env", sorted(ENVS))
def test_onnx_parity_every_env(trained, env):
    trainer, out = trained(env)
    graph, outputs, disc = _graphs(trainer)
    policy = Path(out, "policy.onnx").read_bytes()
    discriminator = Path(out, "discriminator.onnx").read_bytes()
    worst = check_parity(graph, policy, lambda b: _example(trainer, b, 100 + b), ["obs", "z"],
                         batches=(1, 7, 1024))
    assert worst <= 1e-5
    worst = check_parity(disc, discriminator, lambda b: _example(trainer, b, 200 + b)[:1],
                         ["obs"], batches=(1, 7, 1024))
    assert worst <= 1e-5
    model = onnx.load_model_from_string(policy)
    onnx.checker.check_model(model, full_check=True)
    assert model.opset_import[0].version == 17
    session = ort.InferenceSession(policy, providers=["CPUExecutionProvider"])
    assert [o.name for o in session.get_outputs()] == outputs
    assert session.get_inputs()[0].shape[0] == "batch"


@pytest.mark.parametrize("env", ["mountaincar", "cartpole"])
def test_parity_inputs_lie_inside_the_observation_bounds(trained, env):
    # a velocity of 1 is 14 times MountainCar's range: off-distribution inputs made float32's
    # rounding, not the export, fail the check
    trainer, _ = trained(env)
    obs, z = _example(trainer, 4096, 0)
    space = trainer.env.observation_space
    low, high = space.low[: trainer.obs_dim], space.high[: trainer.obs_dim]
    bounded = np.isfinite(low) & np.isfinite(high)
    assert bounded.any()
    x = obs.numpy()
    assert ((x >= low) & (x <= high))[:, bounded].all()
    # spread over the bounds, and standard normal where there are none (CartPole's velocities)
    np.testing.assert_allclose(x[:, bounded].std(axis=0), (high - low)[bounded] / 12 ** 0.5,
                               rtol=0.05)
    np.testing.assert_allclose(x[:, ~bounded].std(axis=0), 1.0, rtol=0.05)
    np.testing.assert_allclose(z.sum(dim=1).numpy(), 1.0, rtol=1e-5)


@pytest.mark.parametrize("env", ["pendulum", "halfcheetah", "cartpole", "mountaincar"])
def test_onnx_action_matches_sb3_predict(trained, env):
    trainer, out = trained(env)
    session = ort.InferenceSession(f"{out}/policy.onnx", providers=["CPUExecutionProvider"])
    obs, z = (x.numpy() for x in _example(trainer, 33, 5))
    got = session.run(["action"], {"obs": obs, "z": z})[0]
    want = trainer.predict(obs, z, deterministic=True)
    if got.dtype == np.int64:
        np.testing.assert_array_equal(got, want)
    else:
        np.testing.assert_allclose(got, want, atol=1e-5)
        space = trainer.env.action_space
        assert np.all(got >= space.low - 1e-6) and np.all(got <= space.high + 1e-6)


def test_export_json_fields(trained):
    trainer, out = trained("halfcheetah")
    fields = json.loads(Path(out, "export.json").read_text())
    assert fields["N"] == 4 and fields["K"] == 10 and fields["algorithm"] == "lts"
    assert fields["env"]["observation_space"]["shape"] == [17]
    assert fields["env"]["action_space"]["shape"] == [6]
    assert fields["training"]["steps"] == 300
    # the held-out accuracy by hand: each primitive run deterministically for 4 episodes of
    # its own seeds (10000 + 4 i + e), the states after a burn-in of 50 steps classified
    from skilllib.envs import make_env

    horizon, per_skill = trainer.config.horizon, []
    for i in range(4):
        hits = []
        for e in range(4):
            env = make_env("halfcheetah", max_episode_steps=horizon)
            obs, _ = env.reset(seed=10_000 + 4 * i + e)
            for t in range(horizon):
                if t >= 50:
                    hits.append(int(trainer.discriminate(obs[None]).argmax()) == i)
                obs, *_ = env.step(trainer.predict(obs[None], np.eye(4, dtype=np.float32)[[i]])[0])
        per_skill.append(float(np.mean(hits)))
    assert fields["metrics"]["heldout_per_skill_accuracy"] == pytest.approx(per_skill)
    assert fields["metrics"]["heldout_discriminator_accuracy"] == pytest.approx(
        float(np.mean(per_skill)))
    assert fields["package_versions"]["torch"] == torch.__version__


def test_trace_batch_must_be_at_least_two(trained):
    from export import to_onnx

    trainer, _ = trained("pendulum")
    _, _, disc = _graphs(trainer)
    with pytest.raises(ValueError, match="at least 2"):
        to_onnx(disc, (torch.zeros(1, 3),), ["obs"], ["log_probs"])
