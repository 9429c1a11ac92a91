"""SkillObjective, the heart of LTS: discriminator step, relabelling, reward at sampling."""

import copy

import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from skilllib.latents import sample_latents
from skilllib.train.buffer import SkillReplayBuffer
from skilllib.train.discriminator import Discriminator, soft_cross_entropy
from skilllib.train.objective import SkillObjective
from skilllib.train.rewards import REWARDS

OBS, N = 3, 4


def _buffer(rows: int = 0, seed: int = 0) -> SkillReplayBuffer:
    space = spaces.Box(-np.inf, np.inf, (OBS + N,), np.float32)
    buffer = SkillReplayBuffer(4096, space, spaces.Box(-1, 1, (1,), np.float32), device="cpu")
    rng = np.random.default_rng(seed)
    for _ in range(rows):
        z = np.eye(N, dtype=np.float32)[rng.integers(N)]
        obs = np.concatenate([rng.normal(size=OBS).astype(np.float32), z])[None]
        nxt = np.concatenate([rng.normal(size=OBS).astype(np.float32), z])[None]
        buffer.add(obs, nxt, rng.uniform(-1, 1, (1, 1)), np.zeros(1), np.zeros(1), [{}])
    return buffer


def _batch(rows: int, z: np.ndarray, seed: int = 0, reward: float = 0.0) -> ReplayBufferSamples:
    gen = torch.Generator().manual_seed(seed)
    z = torch.as_tensor(z, dtype=torch.float32)
    obs = torch.cat([torch.randn(rows, OBS, generator=gen), z], 1)
    nxt = torch.cat([torch.randn(rows, OBS, generator=gen), z], 1)
    return ReplayBufferSamples(obs, torch.zeros(rows, 1), nxt, torch.zeros(rows, 1),
                               torch.full((rows, 1), reward), None)


def _objective(buffer=None, **kw) -> SkillObjective:
    torch.manual_seed(0)
    disc = Discriminator(OBS, N, hidden=16, layers=2)
    args = {"n_skills": N, "p_transition": 1.0, "mixes": (0.25, 0.5, 0.75), "relabel_fraction": 0.5,
                "seed": 3}
    args.update(kw)
    return SkillObjective(disc, buffer if buffer is not None else _buffer(), **args)


def _one_hot(rows: int, seed: int = 0) -> np.ndarray:
    return np.eye(N, dtype=np.float32)[np.random.default_rng(seed).integers(N, size=rows)]


def _expected_step(disc: Discriminator, lr: float, state, z) -> dict:
    """One Adam step of the soft-label cross-entropy, done by hand on a copy."""
    ref = copy.deepcopy(disc)
    opt = torch.optim.Adam(ref.parameters(), lr=lr)
    opt.zero_grad()
    soft_cross_entropy(ref(state), z).backward()
    opt.step()
    return ref.state_dict()


def test_discriminator_learns_from_the_collected_latents_never_relabelled_ones():
    objective = _objective(relabel_fraction=1.0)
    z = _one_hot(256)
    batch = _batch(256, z)
    expected = _expected_step(objective.discriminator, 5e-4, batch.next_observations[:, :OBS],
                              batch.next_observations[:, OBS:])
    out = objective.apply(batch)
    # every row was relabelled (to transitional latents: p_transition = 1), the update was not
    assert not torch.equal(out.next_observations[:, OBS:], batch.next_observations[:, OBS:])
    for key, value in objective.discriminator.state_dict().items():
        torch.testing.assert_close(value, expected[key], rtol=0, atol=1e-7)


def test_relabelled_rows_share_one_latent_in_obs_and_next_obs_at_the_asked_share():
    objective = _objective(relabel_fraction=0.3)
    rows = 20_000
    batch = _batch(rows, _one_hot(rows))
    out = objective.apply(batch)
    z, z_next = out.observations[:, OBS:], out.next_observations[:, OBS:]
    torch.testing.assert_close(z, z_next, rtol=0, atol=0)
    # the states are untouched
    torch.testing.assert_close(out.observations[:, :OBS], batch.observations[:, :OBS])
    torch.testing.assert_close(out.next_observations[:, :OBS], batch.next_observations[:, :OBS])
    # originals are one-hot; relabels are transitional (p_transition = 1), so they are countable
    relabelled = (z.max(1).values < 0.999).float().mean().item()
    assert relabelled == pytest.approx(0.3, abs=0.015)
    assert set(np.round(np.unique(z[z.max(1).values < 0.999].numpy()), 4)) == {0, .25, .5, .75}


@pytest.mark.parametrize("reward", sorted(REWARDS))
def test_reward_is_the_reward_function_of_the_discriminator_on_next_state_and_relabelled_z(reward):
    objective = _objective(reward=reward, alpha=0.7)
    before = copy.deepcopy(objective.discriminator)
    batch = _batch(512, _one_hot(512), reward=1e6)  # the env's stored reward must not leak
    out = objective.apply(batch)
    with torch.no_grad():
        log_q = before(batch.next_observations[:, :OBS])
    expected = REWARDS[reward](log_q, out.next_observations[:, OBS:], 0.7).reshape(-1, 1)
    torch.testing.assert_close(out.rewards, expected, rtol=0, atol=1e-6)
    assert out.rewards.abs().max().item() < 100


def test_primitive_only_trains_on_one_hot_rows_only():
    objective = _objective(primitive_only=True, relabel_fraction=0.0)
    mixed = np.concatenate([_one_hot(100), sample_latents(np.random.default_rng(1), 100, N, 1.0,
                                                          (0.25, 0.5, 0.75))])
    batch = _batch(200, mixed)
    expected = _expected_step(objective.discriminator, 5e-4, batch.next_observations[:100, :OBS],
                              batch.next_observations[:100, OBS:])
    objective.apply(batch)
    for key, value in objective.discriminator.state_dict().items():
        torch.testing.assert_close(value, expected[key], rtol=0, atol=1e-7)

    # a batch without any primitive row leaves the discriminator as it was
    only_mixed = _batch(100, mixed[100:])
    before = copy.deepcopy(objective.discriminator.state_dict())
    out = objective.apply(only_mixed)
    for key, value in objective.discriminator.state_dict().items():
        torch.testing.assert_close(value, before[key], rtol=0, atol=0)
    assert out.rewards.shape == (100, 1)


def test_extra_discriminator_updates_draw_raw_batches_from_the_buffer():
    buffer = _buffer(rows=500)
    objective = _objective(buffer=buffer, disc_updates=3)
    calls = []

    class Spy:  # the extra batches would pass through here if they were hooked
        relabel = staticmethod(objective.relabel)

        def __call__(self, batch, collected):
            calls.append(1)
            return objective(batch, collected)

    buffer.batch_hook = Spy()
    objective.apply(_batch(64, _one_hot(64)))
    state = objective.optimizer.state_dict()["state"]
    assert {int(s["step"]) for s in state.values()} == {3}
    assert calls == []  # the extra batches came from sample_raw, not through the hook


def test_metrics_are_summed_per_batch_and_flushed():
    objective = _objective(relabel_fraction=0.0)
    expected = {"train/discriminator_accuracy": [], "train/discriminator_loss": [],
                "train/intrinsic_reward": []}
    for seed in range(3):
        z = np.eye(N, dtype=np.float32)[np.arange(256) % N]
        # a quarter of the rows transitional: the accuracy counts the one-hot rows only
        z[::4] = z[::4] * 0.75 + np.roll(z[::4], 1, axis=1) * 0.25
        one_hot = np.arange(256) % 4 != 0
        batch = _batch(256, z, seed=seed)
        with torch.no_grad():
            log_q = objective.discriminator(batch.next_observations[:, :OBS])
        zt = torch.as_tensor(z)
        expected["train/discriminator_accuracy"].append(
            (log_q.argmax(1) == zt.argmax(1))[one_hot].float().mean().item())
        expected["train/discriminator_loss"].append(soft_cross_entropy(log_q, zt).item())
        expected["train/intrinsic_reward"].append(
            REWARDS["kl"](log_q, zt, 1.0).mean().item())
        objective.apply(batch)
    flushed = objective.flush_metrics()
    for key, values in expected.items():
        assert flushed[key] == pytest.approx(np.mean(values), rel=1e-5), key
        assert objective.totals.counts[key] == 3
    assert objective.flush_metrics() == {}  # flushed means are forgotten, totals kept
    assert objective.totals.means() == pytest.approx(flushed)


def test_buffer_relabels_a_copy_and_samples_the_rows_sb3_would():
    from stable_baselines3.common.buffers import ReplayBuffer

    buffer = _buffer(rows=300)
    stored = buffer.observations.copy()
    np.random.seed(4)
    plain = ReplayBuffer.sample(buffer, 64)  # SB3's own sampling, no hook
    objective = _objective(buffer=buffer, relabel_fraction=0.5)
    buffer.batch_hook = objective
    np.random.seed(4)
    hooked = buffer.sample(64)
    np.testing.assert_array_equal(buffer.observations, stored)  # the buffer is untouched
    torch.testing.assert_close(hooked.actions, plain.actions)
    torch.testing.assert_close(hooked.next_observations[:, :OBS], plain.next_observations[:, :OBS])
    changed = (hooked.observations[:, OBS:] != plain.observations[:, OBS:]).any(dim=1)
    assert 0 < changed.float().mean().item() < 1  # some rows relabelled, the rest as stored
    torch.testing.assert_close(hooked.observations[:, OBS:], hooked.next_observations[:, OBS:])
    np.random.seed(4)
    raw = buffer.sample_raw(64)
    torch.testing.assert_close(raw.observations, plain.observations)


@pytest.mark.parametrize("contiguous", [True, False])
def test_hooked_sampling_gathers_sb3s_rows_over_several_envs(contiguous):
    from stable_baselines3.common.buffers import ReplayBuffer

    space = spaces.Box(-np.inf, np.inf, (OBS + N,), np.float32)
    buffer = SkillReplayBuffer(500, space, spaces.Box(-1, 1, (2,), np.float32), device="cpu",
                               n_envs=3)
    rng = np.random.default_rng(5)
    for _ in range(200):
        z = np.eye(N, dtype=np.float32)[rng.integers(N, size=3)]
        obs = np.concatenate([rng.normal(size=(3, OBS)).astype(np.float32), z], axis=1)
        nxt = np.concatenate([rng.normal(size=(3, OBS)).astype(np.float32), z], axis=1)
        dones = rng.random(3) < 0.2
        infos = [{"TimeLimit.truncated": bool(rng.random() < 0.5)} for _ in range(3)]
        buffer.add(obs, nxt, rng.uniform(-1, 1, (3, 2)), rng.normal(size=3), dones, infos)
    if not contiguous:  # e.g. a buffer whose arrays were replaced by strided ones
        buffer.actions = np.asfortranarray(buffer.actions)
        buffer.dones = buffer.dones.T.copy().T
    np.random.seed(6)
    plain = ReplayBuffer.sample(buffer, 128)
    buffer.batch_hook = _objective(buffer=buffer, relabel_fraction=0.0)
    np.random.seed(6)
    hooked = buffer.sample(128)
    for field in ("observations", "actions", "next_observations", "dones"):
        torch.testing.assert_close(getattr(hooked, field), getattr(plain, field), msg=field)
    assert plain.dones.sum() > 0  # some terminal rows: dones * (1 - timeouts) was compared


def test_reward_shift_is_added_to_every_reward():
    plain = _objective(relabel_fraction=0.0)
    shifted = _objective(relabel_fraction=0.0, reward_shift=1.5)
    batch = _batch(64, _one_hot(64))
    torch.testing.assert_close(shifted.apply(batch).rewards, plain.apply(batch).rewards + 1.5)


def test_reward_scale_multiplies_every_reward_before_the_shift():
    plain = _objective(relabel_fraction=0.0)
    scaled = _objective(relabel_fraction=0.0, reward_scale=4.0, reward_shift=1.0)
    batch = _batch(64, _one_hot(64))
    torch.testing.assert_close(scaled.apply(batch).rewards, 4.0 * plain.apply(batch).rewards + 1)


def test_input_noise_perturbs_what_the_discriminator_sees_in_training_only():
    batch = _batch(256, _one_hot(256))
    plain, noisy = _objective(relabel_fraction=0.0), _objective(relabel_fraction=0.0,
                                                                input_noise=0.5)
    state, z = plain.split(batch.next_observations)
    # the noisy update and reward are those of the plain discriminator on s' + 0.5 ε, with ε
    # drawn from the objective's own generator (what checkpoints keep)
    eps = np.random.default_rng([3, 0x0B1])
    eps.random(256)  # relabel's draw of which rows to relabel comes first
    moved = state + 0.5 * torch.from_numpy(eps.standard_normal((256, OBS), dtype=np.float32))
    expected_reward = REWARDS["kl"](plain.discriminator(moved).detach(), z, 1.0).reshape(-1, 1)
    expected = _expected_step(plain.discriminator, 5e-4, moved, z)
    out = noisy.apply(batch)
    torch.testing.assert_close(out.rewards, expected_reward)
    for key, value in noisy.discriminator.state_dict().items():
        torch.testing.assert_close(value, expected[key], atol=1e-6, rtol=1e-5)
    # the module itself (what export traces) stays noise-free: its forward is the bare MLP
    disc = noisy.discriminator
    with torch.no_grad():
        torch.testing.assert_close(disc(state),
                                   torch.log_softmax(disc.net(disc.features(state)), dim=-1))
    assert not torch.equal(plain.apply(batch).rewards, out.rewards)


def test_input_noise_must_be_a_finite_non_negative_number():
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="input_noise"):
            _objective(input_noise=bad)


def test_mixup_steps_on_mixed_rows_and_leaves_reward_and_metrics_on_the_sampled_ones():
    batch = _batch(256, _one_hot(256))
    plain = _objective(relabel_fraction=0.0)
    mixed = _objective(relabel_fraction=0.0, mixup=0.4)
    state, z = plain.split(batch.next_observations)
    # the mixed rows by hand, from the objective's own generator (what checkpoints keep)
    rng = np.random.default_rng([3, 0x0B1])
    rng.random(256)  # relabel's draw of which rows to relabel comes first
    lam = torch.from_numpy(rng.beta(0.4, 0.4, size=(256, 1)).astype(np.float32))
    other = torch.from_numpy(rng.permutation(256))
    mixed_state = lam * state + (1 - lam) * state[other]
    mixed_z = lam * z + (1 - lam) * z[other]
    np.testing.assert_allclose(mixed_z.sum(dim=1).numpy(), 1.0, rtol=1e-6)  # on the simplex
    assert 0 < float(((mixed_z > 0) & (mixed_z < 1)).any(dim=1).float().mean()) < 1
    expected = _expected_step(plain.discriminator, 5e-4, mixed_state, mixed_z)
    # the reward is the discriminator's before the step, on the rows as sampled
    expected_reward = REWARDS["kl"](plain.discriminator(state).detach(), z, 1.0).reshape(-1, 1)
    out = mixed.apply(batch)
    torch.testing.assert_close(out.rewards, expected_reward)
    for key, value in mixed.discriminator.state_dict().items():
        torch.testing.assert_close(value, expected[key], atol=1e-6, rtol=1e-5)
    plain.apply(batch)
    # the accuracy is of the sampled one-hot rows (the same before the step either way)
    assert (mixed.flush_metrics()["train/discriminator_accuracy"]
            == plain.flush_metrics()["train/discriminator_accuracy"])
    assert not all(torch.equal(a, b) for a, b in zip(mixed.discriminator.parameters(),
                                                     plain.discriminator.parameters()))


def test_mixup_must_be_a_finite_non_negative_number_without_primitive_only():
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="mixup"):
            _objective(mixup=bad)
    with pytest.raises(ValueError, match="primitive_only"):
        _objective(mixup=0.4, primitive_only=True)


def test_still_transitions_teach_the_uniform_posterior_and_pay_a_uniform_posteriors_reward():
    rows = 256
    z = _one_hot(rows)
    batch = _batch(rows, z)
    # half the rows hold still: s' = s + 0.01 (below 0.05 in every dim); the rest move
    obs = batch.observations.clone()
    still = torch.arange(rows) % 2 == 0
    obs[still, :OBS] = batch.next_observations[still, :OBS] + 0.01
    batch = batch._replace(observations=obs)
    plain = _objective(relabel_fraction=0.0)
    objective = _objective(relabel_fraction=0.0, still_below=0.05)
    state, latents = plain.split(batch.next_observations)
    torch.testing.assert_close(objective.still(obs[:, :OBS], state), still)
    targets = torch.where(still[:, None], 1.0 / N, latents)
    expected = _expected_step(plain.discriminator, 5e-4, state, targets)
    log_q = plain.discriminator(state).detach()
    expected_reward = REWARDS["kl"](torch.where(still[:, None], -np.log(N), log_q), latents,
                                    1.0).reshape(-1, 1)
    out = objective.apply(batch)
    for key, value in objective.discriminator.state_dict().items():
        torch.testing.assert_close(value, expected[key], atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(out.rewards, expected_reward)
    # a still primitive is paid exactly 0 (log N + log 1/N); the moving rows as without it
    torch.testing.assert_close(out.rewards[still], torch.zeros(int(still.sum()), 1))
    torch.testing.assert_close(out.rewards[~still], plain.apply(batch).rewards[~still])
    assert objective.flush_metrics()["train/still_share"] == pytest.approx(0.5)


def test_still_penalty_lowers_the_still_rows_reward_only():
    rows = 64
    batch = _batch(rows, _one_hot(rows))
    obs = batch.observations.clone()
    still = torch.arange(rows) < 16
    obs[still, :OBS] = batch.next_observations[still, :OBS]
    batch = batch._replace(observations=obs)
    uniform = _objective(relabel_fraction=0.0, still_below=0.05).apply(batch).rewards
    penalised = _objective(relabel_fraction=0.0, still_below=0.05,
                           still_penalty=np.log(N)).apply(batch).rewards
    # a still primitive is paid -penalty (its log-posterior -log N - penalty), the rest alike
    torch.testing.assert_close(penalised[still], torch.full((16, 1), -float(np.log(N))))
    torch.testing.assert_close(penalised[~still], uniform[~still])
    with pytest.raises(ValueError, match="still_penalty"):
        _objective(still_penalty=-1.0)


def test_still_is_measured_on_what_the_discriminator_sees_normalised():
    objective = _objective(still_below=0.05)
    prev = torch.zeros(3, OBS)
    state = torch.tensor([[0.02, 0.0, 0.0], [0.0, 0.0, 0.08], [0.04, -0.04, 0.049]])
    assert objective.still(prev, state).tolist() == [True, False, True]
    # scaled by 1/10 before the discriminator: a change of 0.08 becomes 0.008, still
    objective.discriminator.set_normalisation(np.zeros(OBS), np.full(OBS, 10.0))
    assert objective.still(prev, state).tolist() == [True, True, True]
    # off (0): nothing is still, whatever moves
    assert not _objective().still(prev, prev).any()


def test_still_below_must_be_a_finite_non_negative_number():
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="still_below"):
            _objective(still_below=bad)


def _sequence_buffer(size: int, steps: int, done_at: tuple[int, ...] = ()) -> SkillReplayBuffer:
    """Two envs; env e's state at step t is (t, e, 0) with one-hot skill 0; ``done_at`` steps end
    an episode in both envs."""
    space = spaces.Box(-np.inf, np.inf, (OBS + N,), np.float32)
    # SB3 splits the capacity over the envs: ``size`` rows per env
    buffer = SkillReplayBuffer(2 * size, space, spaces.Box(-1, 1, (1,), np.float32),
                               device="cpu", n_envs=2)
    z = np.eye(N, dtype=np.float32)[0]
    for t in range(steps):
        obs = np.stack([np.concatenate([[t, e, 0.0], z]) for e in (0, 1)]).astype(np.float32)
        nxt = obs.copy()
        nxt[:, 0] += 1
        done = np.full(2, float(t in done_at))
        buffer.add(obs, nxt, np.zeros((2, 1)), np.zeros(2), done, [{}, {}])
    return buffer


def test_earlier_states_are_k_minus_1_steps_back_in_the_same_episode_and_buffer():
    buffer = _sequence_buffer(16, 10, done_at=(4,))
    rows, envs = np.array([9, 9, 6, 5, 2, 0]), np.array([0, 1, 1, 0, 1, 0])
    states, valid = buffer.earlier_states(rows, envs, 3)
    np.testing.assert_array_equal(states, buffer.observations[(rows - 2) % 16, envs])
    np.testing.assert_array_equal(states[:4, 0], rows[:4] - 2)  # the state of step t - 2
    np.testing.assert_array_equal(states[:, 1], envs)
    # row 6 looks back over transition 4, which ended an episode; rows 2 and 0 before the first
    # row; row 5 starts at 3 and crosses 4 too
    assert valid.tolist() == [True, True, False, False, True, False]
    # k = 1: the rows' own states, all valid
    own, ok = buffer.earlier_states(rows, envs, 1)
    np.testing.assert_array_equal(own, buffer.observations[rows, envs])
    assert ok.all()
    # a full buffer: the oldest rows (just at and after pos) have no earlier states left
    full = _sequence_buffer(8, 11)  # rows hold steps 8, 9, 10 at 0, 1, 2 and 3..7 at 3..7
    assert full.full and full.pos == 3
    states, valid = full.earlier_states(np.array([3, 4, 5, 1, 0]), np.zeros(5, int), 3)
    assert valid.tolist() == [False, False, True, True, True]
    np.testing.assert_array_equal(states[2:, 0], [3, 7, 6])


def test_still_over_k_steps_compares_next_state_with_the_state_k_minus_1_back():
    buffer = _sequence_buffer(64, 40)
    one = _objective(buffer, relabel_fraction=0.0, still_below=1.5)
    three = _objective(buffer, relabel_fraction=0.0, still_below=1.5, still_steps=3)
    rows, envs = np.array([10, 20, 1]), np.array([0, 1, 0])
    batch = ReplayBufferSamples(*(torch.from_numpy(a) for a in (
        buffer.observations[rows, envs], buffer.actions[rows, envs],
        buffer.next_observations[rows, envs], np.zeros((3, 1), np.float32),
        np.zeros((3, 1), np.float32))), None)
    # one step moves the state by 1 (< 1.5: still), three steps by 3 (not still); row 1 has no
    # state two steps back, so it is not still
    collected = np.tile(np.eye(N, dtype=np.float32)[0], (3, 1))
    out_one = one(batch, collected)
    out_three = three(batch, collected, buffer.earlier_states(rows, envs, 3))
    assert one.flush_metrics()["train/still_share"] == pytest.approx(1.0)
    assert three.flush_metrics()["train/still_share"] == pytest.approx(0.0)
    torch.testing.assert_close(out_one.rewards, torch.zeros(3, 1))
    assert not torch.equal(out_three.rewards, out_one.rewards)
    with pytest.raises(ValueError, match="earlier states"):
        three(batch, collected)  # without the buffer's earlier states
    with pytest.raises(ValueError, match="still_steps"):
        _objective(still_steps=0)
    with pytest.raises(ValueError, match="disc_updates"):
        _objective(still_steps=2, disc_updates=2)
