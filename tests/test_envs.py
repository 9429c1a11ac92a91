import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from skilllib.envs import ENVS, SkillObservationWrapper, env_info, make_env
from skilllib.latents import is_latent, primitive


@pytest.mark.parametrize("key", sorted(ENVS))
def test_make_env_and_wrapper(key):
    env = make_env(key)
    assert env.spec.max_episode_steps == 250
    info = env_info(key)
    obs_dim = env.observation_space.shape[0]
    assert max(info.feature_dims) < obs_dim
    wrapped = SkillObservationWrapper(env, 4, p_transition=0.5)
    assert wrapped.observation_space.shape == (obs_dim + 4,)
    obs, _ = wrapped.reset(seed=3)
    assert obs.shape == (obs_dim + 4,) and obs.dtype == np.float32
    assert is_latent(obs[obs_dim:], 4)
    np.testing.assert_array_equal(obs[obs_dim:], wrapped.latent)
    obs, *_ = wrapped.step(wrapped.action_space.sample())
    np.testing.assert_array_equal(obs[obs_dim:], wrapped.latent)


def test_wrapper_passes_env_checker():
    check_env(SkillObservationWrapper(make_env("pendulum"), 3, 0.5), skip_render_check=True)


def test_latents_follow_reset_seed():
    a = SkillObservationWrapper(make_env("pendulum"), 4, 0.5)
    b = SkillObservationWrapper(make_env("pendulum"), 4, 0.5)
    za = [a.reset(seed=s)[0][3:] for s in range(10)]
    zb = [b.reset(seed=s)[0][3:] for s in range(10)]
    np.testing.assert_array_equal(za, zb)
    assert len({tuple(z) for z in za}) > 1


def test_fixed_latent():
    env = SkillObservationWrapper(make_env("cartpole"), 3, 0.5)
    env.set_latent(primitive(2, 3))
    for seed in range(3):
        np.testing.assert_array_equal(env.reset(seed=seed)[0][4:], [0, 0, 1])
    with pytest.raises(ValueError):
        env.set_latent(np.array([0.5, 0.6, 0.0], np.float32))


def test_unknown_key_and_bad_space():
    with pytest.raises(ValueError, match="unknown env 'acrobat'"):
        make_env("acrobat")
    with pytest.raises(TypeError, match="flat Box"):
        SkillObservationWrapper(gym.make("FrozenLake-v1"), 3)
