import math

import numpy as np
import pytest
import torch

from skilllib.train.rewards import entropy, lts_reward, paper_eq10_reward


def diayn_reward(log_q, index):
    """DIAYN's reward ``r = log q_φ(ω_i|s') - log p(ω_i)``, uniform ``p``, for skill ``index``
    (the paper's formula, written here to check that one-hot LTS is exactly it)."""
    n = log_q.shape[-1]
    if isinstance(log_q, torch.Tensor):
        idx = torch.as_tensor(index, device=log_q.device).long().reshape(-1, 1)
        picked = torch.gather(log_q, -1, idx).squeeze(-1)
    else:
        idx = np.asarray(index).astype(np.int64).reshape(-1, 1)
        picked = np.take_along_axis(np.asarray(log_q), idx, axis=-1)[..., 0]
    return picked + math.log(n)


def _log_q(rows):
    return np.log(np.asarray(rows, dtype=np.float64))


def test_one_hot_lts_equals_diayn():
    rng = np.random.default_rng(0)
    logits = rng.normal(size=(64, 4))
    log_q = logits - np.log(np.exp(logits).sum(1, keepdims=True))
    idx = rng.integers(4, size=64)
    z = np.eye(4)[idx]
    for alpha in (0.0, 1.0, 2.5):
        np.testing.assert_allclose(lts_reward(log_q, z, alpha), diayn_reward(log_q, idx), atol=1e-12)


def test_lts_reward_by_hand():
    # q = (0.5, 0.5, 0, 0)+eps-free case: z = (0.5, 0.5, 0, 0): log N + 2·0.5·log 0.5 + α·log 2
    log_q = _log_q([[0.5, 0.5, 1e-300, 1e-300]])
    z = np.array([[0.5, 0.5, 0.0, 0.0]])
    np.testing.assert_allclose(lts_reward(log_q, z, 1.0), [math.log(4)], atol=1e-12)
    np.testing.assert_allclose(lts_reward(log_q, z, 0.0), [math.log(4) - math.log(2)], atol=1e-12)
    # z = (0.75, 0.25), q = (0.5, 0.25, 0.25): log 3 + 0.75 log .5 + 0.25 log .25 + α H
    log_q = _log_q([[0.5, 0.25, 0.25]])
    z = np.array([[0.75, 0.25, 0.0]])
    h = -(0.75 * math.log(0.75) + 0.25 * math.log(0.25))
    expect = math.log(3) + 0.75 * math.log(0.5) + 0.25 * math.log(0.25)
    np.testing.assert_allclose(lts_reward(log_q, z, 0.0), [expect], atol=1e-12)
    np.testing.assert_allclose(lts_reward(log_q, z, 1.0), [expect + h], atol=1e-12)


def test_alpha_one_is_log_n_minus_kl():
    rng = np.random.default_rng(1)
    q = rng.dirichlet(np.ones(4), size=32)
    z = np.zeros((32, 4))
    z[:, 0], z[:, 2] = 0.3, 0.7
    kl = (z * (np.log(np.where(z > 0, z, 1)) - np.log(q))).sum(1)
    np.testing.assert_allclose(lts_reward(np.log(q), z, 1.0), math.log(4) - kl, atol=1e-12)


def test_reward_peaks_where_posterior_equals_latent():
    z = np.array([[0.25, 0.75, 0.0]])
    shares = np.linspace(0.05, 0.95, 19)
    rewards = [lts_reward(_log_q([[1 - s - 1e-6, s, 1e-6]]), z, 1.0)[0] for s in shares]
    assert shares[int(np.argmax(rewards))] == pytest.approx(0.75)


def test_entropy_by_hand():
    np.testing.assert_allclose(entropy(np.array([[1.0, 0, 0], [0.5, 0.5, 0]])), [0, math.log(2)])


def test_paper_eq10_by_hand():
    log_q = _log_q([[0.5, 0.25, 0.25]])
    z = np.array([[1.0, 0.0, 0.0]])
    v = np.log([0.5, 0.25, 0.25]) + np.array([1.0, 0, 0])
    np.testing.assert_allclose(paper_eq10_reward(log_q, z, 1.0), [np.linalg.norm(v) / 3])
    np.testing.assert_allclose(
        paper_eq10_reward(log_q, z, 0.0), [np.linalg.norm(np.log([0.5, 0.25, 0.25])) / 3]
    )


def test_torch_matches_numpy():
    rng = np.random.default_rng(2)
    q = rng.dirichlet(np.ones(4), size=16).astype(np.float32)
    z = np.zeros((16, 4), np.float32)
    z[:, 1], z[:, 3] = 0.5, 0.5
    z[:4] = np.eye(4, dtype=np.float32)
    log_q = np.log(q)
    tq, tz = torch.from_numpy(log_q), torch.from_numpy(z)
    for fn in (lts_reward, paper_eq10_reward):
        out = fn(tq, tz, 0.7)
        assert isinstance(out, torch.Tensor) and out.shape == (16,)
        np.testing.assert_allclose(out.numpy(), fn(log_q, z, 0.7), rtol=1e-5, atol=1e-5)
    idx = np.arange(16) % 4
    np.testing.assert_allclose(
        diayn_reward(tq, torch.from_numpy(idx)).numpy(), diayn_reward(log_q, idx), atol=1e-6
    )
