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


def test_a_choice_may_break_a_float32_tie_either_way_but_no_more():
    from export.meta import choice_gap

    scores = np.array([[1.0, 3.0, 2.0], [5.0, 5.0 + 1e-7, -1.0]])
    assert choice_gap([[1], [1]], scores, [3]) == 0.0  # every choice the argmax
    # the second row's near-tie broken the other way: float32's rounding, relative to |best|
    assert choice_gap([[1], [0]], scores, [3]) == pytest.approx(1e-7 / 5, rel=1e-3)
    assert choice_gap([[2], [1]], scores, [3]) == pytest.approx(1 / 3)  # a real miss
    # components side by side (MultiDiscrete): each judged within its own columns
    two = np.array([[0.0, 1.0, 4.0, 2.0, 0.0]])
    assert choice_gap([[1, 0]], two, [2, 3]) == 0.0
    assert choice_gap([[1, 1]], two, [2, 3]) == pytest.approx(2 / 4)
    with pytest.raises(AssertionError, match="choice 3 out of range for 3 actions"):
        choice_gap([[3], [0]], scores, [3])


def test_a_dqn_master_exports_its_greedy_choice_and_refuses_another(tmp_path):
    import gymnasium as gym
    from stable_baselines3 import DQN

    from export.meta import DQNPolicyGraph, _example, check_choice_parity, export_master
    from export.onnx_graphs import to_onnx

    env = gym.make("CartPole-v1")
    model = DQN("MlpPolicy", env, seed=0, device="cpu", learning_starts=0)
    info = export_master(model, tmp_path, {"mode": "select"})
    assert info["parity_max_abs_diff"]["policy"] <= 1e-5
    session = ort.InferenceSession(str(tmp_path / "policy.onnx"))
    (obs,) = _example(4, 64, 3)
    want = model.predict(obs.numpy(), deterministic=True)[0]
    np.testing.assert_array_equal(session.run(None, {"obs": obs.numpy()})[0].ravel(), want)
    # with VecNormalize's frozen statistics in the graph: the raw observation goes in
    mean, var = np.array([0.5, -1.0, 0.0, 2.0]), np.array([4.0, 0.25, 1.0, 9.0])
    export_master(model, tmp_path / "normalised", {"mode": "select"}, (mean, var, 1e-8, 10.0))
    session = ort.InferenceSession(str(tmp_path / "normalised" / "policy.onnx"))
    scaled = np.clip((obs.numpy() - mean) / np.sqrt(var + 1e-8), -10, 10).astype(np.float32)
    np.testing.assert_array_equal(session.run(None, {"obs": obs.numpy()})[0].ravel(),
                                  model.predict(scaled, deterministic=True)[0])
    # a graph that chooses otherwise (the worst action) is refused, not published
    graph = DQNPolicyGraph(model.q_net).eval()

    class Worst(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.graph = graph

        def forward(self, x):
            return self.graph.scores(x).argmin(dim=-1, keepdim=True)

    data = to_onnx(Worst().eval(), _example(4, 4, 0), ["obs"], ["action"])
    with pytest.raises(AssertionError, match="below the best score"):
        check_choice_parity(graph, data, lambda b: _example(4, b, b))
