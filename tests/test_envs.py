from pathlib import Path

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


def test_halfcheetah_model_has_gymnasiums_masses_without_the_deprecated_attribute(tmp_path):
    """The shipped model equals gymnasium's compiled settotalmass="14" model, mass for mass."""
    import os
    import subprocess
    import sys

    ours = make_env("halfcheetah").unwrapped.model
    from skilllib.envs import ASSETS

    model_xml = (ASSETS / ENVS["halfcheetah"].model_file).read_text().split("-->", 1)[1]
    assert "settotalmass" not in model_xml
    # gymnasium's own file, compiled in a child process in tmp_path: it writes MUJOCO_LOG.TXT
    theirs_src = Path(gym.__file__).parent / "envs" / "mujoco" / "assets" / "half_cheetah.xml"
    code = ("import mujoco, numpy, sys; m = mujoco.MjModel.from_xml_path(sys.argv[1]); "
            "numpy.save('ref.npy', numpy.concatenate([m.body_mass, m.body_inertia.ravel(), "
            "m.body_ipos.ravel(), m.geom_size.ravel()]))")
    subprocess.run([sys.executable, "-c", code, str(theirs_src)], cwd=tmp_path, check=True,
                   capture_output=True, env={**os.environ})
    ref = np.load(tmp_path / "ref.npy")
    mine = np.concatenate([ours.body_mass, ours.body_inertia.ravel(), ours.body_ipos.ravel(),
                           ours.geom_size.ravel()])
    np.testing.assert_allclose(mine, ref, rtol=1e-12, atol=1e-12)
    assert ours.body_mass.sum() == pytest.approx(14.0, abs=1e-9)
    # world, torso and six limbs; three root slides/hinges and six joints; six motors
    assert (ours.nbody, ours.njnt, ours.nu) == (8, 9, 6)


def test_halfcheetah_loads_quietly(tmp_path):
    """No deprecation warning and no MUJOCO_LOG.TXT in the working directory."""
    import subprocess
    import sys

    code = ("from skilllib.envs import make_env; e = make_env('halfcheetah'); e.reset(seed=0); "
            "[e.step(e.action_space.sample()) for _ in range(20)]")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, check=True,
                         capture_output=True, text=True)
    assert "settotalmass" not in out.stdout + out.stderr
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


@pytest.mark.parametrize("key", sorted(ENVS))
def test_sim_state_round_trip_restores_the_env_exactly(key):
    from skilllib.envs import get_sim_state, set_sim_state

    a, b = make_env(key), make_env(key)
    a.reset(seed=1)
    a.action_space.seed(0)
    for _ in range(10):
        obs, *_ = a.step(a.action_space.sample())
    b.reset(seed=99)
    np.testing.assert_array_equal(set_sim_state(b, get_sim_state(a)), obs)
    np.testing.assert_array_equal(get_sim_state(b), get_sim_state(a))
    for _ in range(20):
        action = a.action_space.sample()
        np.testing.assert_array_equal(a.step(action)[0], b.step(action)[0])
    with pytest.raises(ValueError, match="state has"):
        set_sim_state(b, np.zeros(99))
