"""The fast SAC updates are SB3's SAC (and the reference DiscreteSAC), step for step."""

import copy

import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.logger import configure
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from torch import nn

from skilllib.train.config import SkillConfig
from skilllib.train.discrete_sac import DiscreteSAC
from skilllib.train.fast.actor import sample_squashed
from skilllib.train.fast.adam import FusedAdamStep
from skilllib.train.fast.discrete_sac import FastDiscreteSAC
from skilllib.train.fast.glue import uniform_box, warmup_actions
from skilllib.train.fast.passes import (
    bind,
    linear_stack_backward,
    linear_stack_forward,
    stacked_backward,
    stacked_forward,
)
from skilllib.train.fast.sac import FastSAC
from skilllib.train.trainer import make_skill_vec_env

B = 256  # a multiple of 16: SB3's two noise draws and FastSAC's one give the same numbers


def same_start(fast: FastSAC, reference: SAC) -> None:
    """Give ``fast`` exactly the actor, critics and entropy coefficient of an SB3 ``reference``."""
    fast.actor.load_state_dict(reference.actor.state_dict())
    fast.critic.load_from(reference.critic)
    fast.critic_target.load_from(reference.critic_target)
    if reference.log_ent_coef is not None:
        with torch.no_grad():
            fast.log_ent_coef.copy_(reference.log_ent_coef)


class _Fixed:
    """A replay buffer that returns one batch, so both algorithms see the same data."""

    def __init__(self, batch):
        self.batch = batch

    def sample(self, *args, **kwargs):
        return self.batch


def _batch(obs_dim: int, actions: torch.Tensor, seed: int = 1) -> ReplayBufferSamples:
    g = torch.Generator().manual_seed(seed)
    return ReplayBufferSamples(
        torch.randn(B, obs_dim, generator=g), actions, torch.randn(B, obs_dim, generator=g),
        (torch.rand(B, 1, generator=g) < 0.1).float(), torch.randn(B, 1, generator=g), None)


def _max_diff(a, b) -> float:
    return max(float((x - y).detach().abs().max()) for x, y in zip(a, b))


@pytest.mark.parametrize("env, hidden, ent_coef", [("pendulum", 32, "auto"),
                                                   ("halfcheetah", 64, "auto"),
                                                   ("pendulum", 32, 0.1)])
def test_fast_sac_equals_sb3_sac_step_for_step(env, hidden, ent_coef):
    config = SkillConfig(env=env, n_envs=1, tensorboard=False)
    kw = {"batch_size": B, "learning_starts": 0, "policy_kwargs": {"net_arch": [hidden] * 3},
              "device": "cpu", "seed": 0, "ent_coef": ent_coef}
    reference = SAC("MlpPolicy", make_skill_vec_env(config), **kw)
    fast = FastSAC("MlpPolicy", make_skill_vec_env(config), **kw)
    same_start(fast, reference)
    act_dim = reference.action_space.shape[0]
    g = torch.Generator().manual_seed(2)
    actions = torch.rand(B, act_dim, generator=g) * 2 - 1
    batch = _batch(reference.observation_space.shape[0], actions)
    for model in (reference, fast):
        model.replay_buffer = _Fixed(batch)
        model.set_logger(configure(None, []))
        torch.manual_seed(5)
        model.train(3, B)
    assert _max_diff(reference.actor.parameters(), fast.actor.parameters()) < 1e-5
    expected = FastSAC("MlpPolicy", make_skill_vec_env(config), **kw)
    expected.critic.load_from(reference.critic)
    expected.critic_target.load_from(reference.critic_target)
    assert _max_diff(expected.critic.parameters(), fast.critic.parameters()) < 1e-5
    assert _max_diff(expected.critic_target.parameters(), fast.critic_target.parameters()) < 1e-5
    if ent_coef == "auto":
        assert float((reference.log_ent_coef - fast.log_ent_coef).abs()) < 1e-6
    # the losses FastSAC computes later, from each step's tensors, are the ones SB3 logs
    logged = fast.train_metrics.means()
    keys = ["train/actor_loss", "train/critic_loss", "train/ent_coef"]
    keys += ["train/ent_coef_loss"] if ent_coef == "auto" else []
    assert sorted(logged) == sorted(keys)
    for key in keys:
        assert logged[key] == pytest.approx(reference.logger.name_to_value[key], rel=1e-4,
                                            abs=1e-6), key
    # and the updates moved every tensor: the comparison is not of untouched weights
    start = FastSAC("MlpPolicy", make_skill_vec_env(config), **kw)
    same_start(start, SAC("MlpPolicy", make_skill_vec_env(config), **kw))
    assert all(not torch.equal(a, b) for a, b in zip(start.actor.parameters(),
                                                    fast.actor.parameters()))


def test_fast_discrete_sac_equals_discrete_sac_step_for_step():
    config = SkillConfig(env="cartpole", n_envs=1, tensorboard=False)
    kw = {"batch_size": B, "learning_starts": 0, "policy_kwargs": {"net_arch": [32] * 3},
              "device": "cpu", "seed": 0}
    reference = DiscreteSAC("MlpPolicy", make_skill_vec_env(config), **kw)
    fast = FastDiscreteSAC("MlpPolicy", make_skill_vec_env(config), **kw)
    fast.actor.load_state_dict(reference.actor.state_dict())
    fast.critic.load_from(reference.critic)
    fast.critic_target.load_from(reference.critic_target)
    with torch.no_grad():
        fast.log_ent_coef.copy_(reference.log_ent_coef)
    g = torch.Generator().manual_seed(3)
    batch = _batch(reference.observation_space.shape[0],
                   torch.randint(0, 2, (B, 1), generator=g).float())
    for model in (reference, fast):
        model.replay_buffer = _Fixed(batch)
        model.set_logger(configure(None, []))
        model.train(3, B)
    assert _max_diff(reference.actor.parameters(), fast.actor.parameters()) < 1e-5
    expected = FastDiscreteSAC("MlpPolicy", make_skill_vec_env(config), **kw)
    expected.critic.load_from(reference.critic)
    expected.critic_target.load_from(reference.critic_target)
    assert _max_diff(expected.critic.parameters(), fast.critic.parameters()) < 1e-5
    assert _max_diff(expected.critic_target.parameters(), fast.critic_target.parameters()) < 1e-5
    assert float((reference.log_ent_coef - fast.log_ent_coef).abs()) < 1e-6
    # the losses computed later from each step's tensors are the ones DiscreteSAC logs
    logged = fast.train_metrics.means()
    keys = ["train/actor_loss", "train/critic_loss", "train/ent_coef", "train/ent_coef_loss"]
    assert sorted(logged) == keys
    for key in keys:
        assert logged[key] == pytest.approx(reference.logger.name_to_value[key], rel=1e-4,
                                            abs=1e-6), key


def test_hand_written_gradients_equal_autograd():
    torch.manual_seed(0)
    layers = [nn.Linear(5, 8), nn.Linear(8, 8), nn.Linear(8, 3)]
    x = torch.randn(40, 5)
    bound = [bind(layer) for layer in layers]
    out, inputs = linear_stack_forward(bound, x, relu_last=True)
    upstream = torch.randn(30, 3)
    grads, grad_x = linear_stack_backward(bound, inputs, out, upstream, relu_last=True, rows=30,
                                          input_grad=True)
    mine = list(zip(grads[::2], grads[1::2]))
    xr = x[:30].clone().requires_grad_(True)
    h = xr
    for layer in layers:
        layer.weight.grad = layer.bias.grad = None
        h = torch.relu(layer(h))
    (h * upstream).sum().backward()
    for layer, (w, b) in zip(layers, mine):
        torch.testing.assert_close(w, layer.weight.grad)
        torch.testing.assert_close(b, layer.bias.grad)
    torch.testing.assert_close(grad_x, xr.grad)


# widths 1-3 run as the transposed products (grads.NARROW), 5 as the plain ones; with ``out``
# the gradients are written into given tensors (an optimiser's flat buffer)
@pytest.mark.parametrize("width", [1, 2, 3, 5])
@pytest.mark.parametrize("into_out", [False, True])
def test_stacked_gradients_equal_autograd(width, into_out):
    torch.manual_seed(width)
    x = torch.randn(40, 5)
    weights = [torch.randn(2, 5, 8, requires_grad=True),
               torch.randn(2, 8, width, requires_grad=True)]
    biases = [torch.randn(2, 1, 8, requires_grad=True),
              torch.randn(2, 1, width, requires_grad=True)]
    q, inputs = stacked_forward(weights, biases, x, 2)
    upstream = torch.randn(2, 40, width)
    out = [torch.full(t.shape, float("nan")) for t in weights + biases] if into_out else None
    mine, grad_x = stacked_backward(weights, biases, inputs, upstream, input_grad=True, out=out)
    if into_out:
        assert mine is out
    for t in weights + biases:
        t.grad = None
    xr = x.clone().requires_grad_(True)
    h = torch.baddbmm(biases[1], torch.relu(torch.baddbmm(biases[0], xr.expand(2, -1, -1),
                                                          weights[0])), weights[1])
    torch.testing.assert_close(q, h)
    (h * upstream).sum().backward()
    for got, t in zip(mine, weights + biases):
        torch.testing.assert_close(got, t.grad)
    torch.testing.assert_close(grad_x, xr.grad)


def test_fused_adam_step_is_torchs_adam_bit_for_bit():
    torch.manual_seed(0)
    a, b = nn.Linear(4, 3), nn.Linear(4, 3)
    b.load_state_dict(a.state_dict())
    opt_a = torch.optim.Adam(a.parameters(), lr=1e-2, fused=True)
    opt_b = torch.optim.Adam(b.parameters(), lr=1e-2, fused=True)
    fast = FusedAdamStep(opt_b)
    for step in range(4):
        x = torch.randn(8, 4)
        for model in (a, b):
            model.zero_grad()
            model(x).square().sum().backward()
        opt_a.step()
        fast.step()
        for p, q in zip(a.parameters(), b.parameters()):
            assert torch.equal(p, q), step
    # a replaced state (a resumed checkpoint) is picked up, not the stale tensors
    opt_b.load_state_dict(copy.deepcopy(opt_a.state_dict()))
    for model in (a, b):
        model.zero_grad()
        model(torch.ones(2, 4)).sum().backward()
    opt_a.step()
    fast.step()
    assert all(torch.equal(p, q) for p, q in zip(a.parameters(), b.parameters()))
    with pytest.raises(ValueError, match="fused=True"):
        FusedAdamStep(torch.optim.Adam(a.parameters()))


def test_fused_adam_step_on_one_flat_buffer_keeps_the_parameters_and_their_state():
    torch.manual_seed(0)
    a, b = nn.Linear(4, 3), nn.Linear(4, 3)
    b.load_state_dict(a.state_dict())
    weight = b.weight
    opt_a = torch.optim.Adam(a.parameters(), lr=1e-2, fused=True)
    opt_b = torch.optim.Adam(b.parameters(), lr=1e-2, fused=True)
    fast = FusedAdamStep(opt_b)
    # the same Parameter objects and values, now views of one buffer
    assert b.weight is weight and torch.equal(b.weight, a.weight)
    assert b.weight.data_ptr() == fast.flat.data_ptr()
    for step in range(3):
        x = torch.randn(8, 4)
        a.zero_grad()
        a(x).square().sum().backward()
        opt_a.step()
        # gradients written straight into the step's flat gradient buffer
        b.zero_grad()
        b(x).square().sum().backward()
        for view, p in zip(fast.grads, b.parameters()):
            view.copy_(p.grad)
        fast.step(fast.grads)
        assert all(torch.equal(p, q) for p, q in zip(a.parameters(), b.parameters())), step
    # the optimiser's state is torch's, per parameter
    for key in ("exp_avg", "exp_avg_sq", "step"):
        for p, q in zip(a.parameters(), b.parameters()):
            assert torch.equal(opt_a.state[p][key], opt_b.state[q][key]), key
    # parameters whose data were replaced would no longer be updated: refused, not silent
    b.weight.data = b.weight.detach().clone()
    with pytest.raises(RuntimeError, match="replaced"):
        fast.step(fast.grads)


def test_collection_samples_the_actions_sb3_would():
    config = SkillConfig(env="pendulum", n_envs=3, tensorboard=False)  # actions in [-2, 2]
    kw = {"learning_starts": 0, "policy_kwargs": {"net_arch": [32] * 3}, "device": "cpu", "seed": 0}
    reference = SAC("MlpPolicy", make_skill_vec_env(config), **kw)
    fast = FastSAC("MlpPolicy", make_skill_vec_env(config), **kw)
    same_start(fast, reference)
    obs = np.random.default_rng(0).normal(size=(3, reference.observation_space.shape[0]))
    for model in (reference, fast):
        model._last_obs = obs.astype(np.float32)
        model.num_timesteps = 10
    torch.manual_seed(3)
    expected_action, expected_buffer = reference._sample_action(learning_starts=0, n_envs=3)
    torch.manual_seed(3)
    action, buffer_action = fast._sample_action(learning_starts=0, n_envs=3)
    np.testing.assert_allclose(action, expected_action, atol=1e-6)
    np.testing.assert_allclose(buffer_action, expected_buffer, atol=1e-6)
    assert np.all(np.abs(buffer_action) <= 1)


def test_fused_sampler_has_sb3s_distribution():
    config = SkillConfig(env="pendulum", n_envs=1, tensorboard=False)
    model = SAC("MlpPolicy", make_skill_vec_env(config), policy_kwargs={"net_arch": [32] * 3},
                device="cpu", seed=0)
    obs = torch.randn(B, model.observation_space.shape[0])
    torch.manual_seed(7)
    expected_actions, expected_log_prob = model.actor.action_log_prob(obs)
    torch.manual_seed(7)
    actions, log_prob = sample_squashed(model.actor, obs)
    torch.testing.assert_close(actions, expected_actions)
    torch.testing.assert_close(log_prob, expected_log_prob, atol=1e-5, rtol=1e-5)


def test_fast_sac_rejects_what_it_does_not_implement():
    config = SkillConfig(env="pendulum", n_envs=1, tensorboard=False)
    with pytest.raises(ValueError, match="gSDE"):
        FastSAC("MlpPolicy", make_skill_vec_env(config), use_sde=True)
    assert np.isfinite(FastSAC("MlpPolicy", make_skill_vec_env(config)).predict(
        np.zeros((1, 7), np.float32))[0]).all()


def test_stacked_critic_forward_equals_sb3s_critics_with_the_same_weights():
    config = SkillConfig(env="halfcheetah", n_envs=1, tensorboard=False)
    reference = SAC("MlpPolicy", make_skill_vec_env(config), policy_kwargs={"net_arch": [64] * 3},
                    device="cpu", seed=0)
    fast = FastSAC("MlpPolicy", make_skill_vec_env(config), policy_kwargs={"net_arch": [64] * 3},
                   device="cpu", seed=0)
    same_start(fast, reference)
    obs, actions = torch.randn(9, 21), torch.rand(9, 6) * 2 - 1
    with torch.no_grad():
        for got, want in zip(fast.critic(obs, actions), reference.critic(obs, actions)):
            torch.testing.assert_close(got, want, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("space", [spaces.Box(-2.0, 2.0, (1,), np.float32),
                                   spaces.Box(np.array([-1.0, 0.0, -3.0]),
                                              np.array([1.0, 5.0, -2.0]), dtype=np.float32),
                                   spaces.Box(-1.0, 1.0, (2, 3), np.float64)])
def test_warmup_actions_are_the_samples_gymnasium_draws(space):
    one_by_one = copy.deepcopy(space)
    space.seed(5)
    one_by_one.seed(5)
    for n in (4, 1, 3):
        expected = np.array([one_by_one.sample() for _ in range(n)])
        drawn = warmup_actions(space, n)
        assert drawn.dtype == expected.dtype and drawn.shape == expected.shape
        np.testing.assert_array_equal(drawn, expected)
    # the generator is left where gymnasium leaves it
    assert space.np_random.random() == one_by_one.np_random.random()


def test_warmup_actions_refuse_a_space_that_is_not_one_uniform_draw():
    half_open = spaces.Box(np.array([0.0, -np.inf]), np.array([1.0, 1.0]), dtype=np.float32)
    assert not uniform_box(half_open) and not uniform_box(spaces.Discrete(3))
    with pytest.raises(TypeError, match="bounded in every dim"):
        warmup_actions(half_open, 2)


def test_fast_sac_warmup_actions_equal_sb3s():
    config = SkillConfig(env="pendulum", n_envs=3, tensorboard=False)  # actions in [-2, 2]
    kw = {"learning_starts": 100, "policy_kwargs": {"net_arch": [32] * 3}, "device": "cpu", "seed": 0}
    reference = SAC("MlpPolicy", make_skill_vec_env(config), **kw)
    fast = FastSAC("MlpPolicy", make_skill_vec_env(config), **kw)
    for _ in range(3):
        expected_action, expected_buffer = reference._sample_action(100, n_envs=3)
        action, buffer_action = fast._sample_action(100, n_envs=3)
        np.testing.assert_array_equal(action, expected_action)
        np.testing.assert_array_equal(buffer_action, expected_buffer)
