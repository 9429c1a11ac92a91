"""The latent smoothness term (skilllib.train.smoothness): its gradient and its effect."""

import numpy as np
import pytest
import torch

from skilllib.train.fast.actor import mean_log_std
from skilllib.train.smoothness import LatentSmoothness
from skilllib.train.trainer import SkillTrainer


def test_pairs_are_neighbouring_latents_of_one_path():
    torch.manual_seed(0)
    term = LatentSmoothness(1.0, n_skills=4, obs_dim=3, K=10)
    obs = torch.randn(500, 7)
    x = term.pairs(obs)
    a, b = x[:500], x[500:]
    torch.testing.assert_close(a[:, :3], obs[:, :3])
    torch.testing.assert_close(b[:, :3], obs[:, :3])
    za, zb = a[:, 3:].numpy(), b[:, 3:].numpy()
    np.testing.assert_allclose(za.sum(1), 1, atol=1e-6)
    np.testing.assert_allclose(zb.sum(1), 1, atol=1e-6)
    # one step of 1/K from ω_i towards ω_j: the start loses 0.1, the target gains 0.1
    step = zb - za
    assert np.allclose(np.sort(step, axis=1)[:, [0, -1]], [-0.1, 0.1], atol=1e-6)
    assert (np.count_nonzero(np.abs(step) > 1e-6, axis=1) == 2).all()
    # every k in 0..K-1 and every ordered pair is drawn
    start = np.argmax(-step, axis=1)
    k = np.rint(10 * (1 - za[np.arange(500), start])).astype(int)
    assert set(k) == set(range(10))
    assert len({(i, j) for i, j in zip(start, np.argmax(step, axis=1))}) == 12


def test_the_hand_written_gradient_is_autograds(tiny):
    trainer = SkillTrainer(tiny(env="pendulum", latent_smoothness=0.7))
    actor = trainer.model.policy.actor
    term = trainer.model.actor_penalty
    torch.manual_seed(1)
    x = term.pairs(torch.randn(64, trainer.obs_dim + 4))
    params = list(actor.parameters())
    grads = [torch.zeros_like(p) for p in params]
    term.add_grads(trainer.model.policy.bound_actor(), x, grads)
    want = torch.autograd.grad(term.loss(lambda v: mean_log_std(actor, v)[0], x), params,
                               allow_unused=True)
    for got, ref in zip(grads, want):
        torch.testing.assert_close(got, torch.zeros_like(got) if ref is None else ref,
                                   atol=1e-6, rtol=1e-5)
    assert grads[-1].abs().max() == 0 and grads[-2].abs().max() == 0  # log_std untouched
    with torch.no_grad():
        assert float(term.last) * 0.7 == pytest.approx(float(term.loss(
            lambda v: mean_log_std(actor, v)[0], x)), rel=1e-5)


def _term_after(tiny, weight: float) -> tuple[float, float]:
    """The term on fixed probe rows before and after a tiny training whose actor starts
    strongly latent-dependent (the first layer's latent columns scaled up)."""
    trainer = SkillTrainer(tiny(env="pendulum", total_steps=500, learning_starts=100,
                                latent_smoothness=weight))
    actor = trainer.model.policy.actor
    with torch.no_grad():
        first = actor.latent_pi[0].weight
        first[:, trainer.obs_dim:] = torch.randn(first.shape[0], 4,
                                                 generator=torch.Generator().manual_seed(3)) * 10
    probe = LatentSmoothness(1.0, 4, trainer.obs_dim)
    torch.manual_seed(7)
    x = probe.pairs(torch.randn(2000, trainer.obs_dim + 4))

    def measure() -> float:
        with torch.no_grad():
            return float(probe.loss(lambda v: mean_log_std(actor, v)[0], x))

    before = measure()
    metrics = trainer.train()
    if weight:
        assert metrics["train/latent_smoothness"] > 0
    else:
        assert "train/latent_smoothness" not in metrics
    return before, measure()


def test_training_with_the_term_smooths_the_policy_along_paths(tiny):
    (start, plain), (same_start, smoothed) = _term_after(tiny, 0.0), _term_after(tiny, 20.0)
    assert start == same_start > 1e-3
    assert smoothed < 0.5 * plain


def test_the_term_is_refused_where_it_does_not_apply(tiny):
    with pytest.raises(ValueError, match="needs algorithm lts"):
        tiny(algorithm="diayn", latent_smoothness=1.0)
    with pytest.raises(ValueError, match="latent_smoothness must be"):
        tiny(latent_smoothness=-1.0)
    with pytest.raises(ValueError, match="discrete action space"):
        SkillTrainer(tiny(env="cartpole", latent_smoothness=1.0))
    with pytest.raises(ValueError, match="reference SAC"):
        SkillTrainer(tiny(env="pendulum", latent_smoothness=1.0, sac_impl="reference"))
