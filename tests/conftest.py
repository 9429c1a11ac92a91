import os

import pytest

from skilllib.train.config import SkillConfig


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: a test of a minute or more, started first (below)")
    if os.environ.get("PYTEST_XDIST_WORKER"):
        # pytest -n: one core per test worker, for torch here and in the processes it starts
        # (two workers of two threads each on two cores run some tests 40x slower)
        import torch

        torch.set_num_threads(1)
        os.environ.setdefault("OMP_NUM_THREADS", "1")


def pytest_collection_modifyitems(config, items):
    """The slow tests first, so that pytest -n's workers do not wait on one at the end."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)


@pytest.fixture
def tiny():
    """A tiny but real training config: a few hundred env steps, small batches."""

    def make(**overrides) -> SkillConfig:
        fields = {
            "total_steps": 300,
            "learning_starts": 100,
            "batch_size": 32,
            "n_envs": 2,
            "buffer_size": 2000,
            "tensorboard": False,
        }
        fields.update(overrides)
        return SkillConfig(**fields)

    return make


_TRAINED: dict = {}


@pytest.fixture(scope="session")
def trained():
    """A tiny trained trainer and its export folder per env key, made once per session."""
    import tempfile

    from export import export_trainer
    from skilllib.train.trainer import SkillTrainer

    root = tempfile.mkdtemp(prefix="skilllib-exports-")

    def get(env: str = "pendulum", algorithm: str = "lts"):
        key = (env, algorithm)
        if key not in _TRAINED:
            config = SkillConfig(env=env, algorithm=algorithm, total_steps=300,
                                 learning_starts=100, batch_size=32, n_envs=2,
                                 buffer_size=2000, tensorboard=False)
            trainer = SkillTrainer(config)
            trainer.train()
            out = f"{root}/{env}-{algorithm}"
            export_trainer(trainer, out)
            _TRAINED[key] = (trainer, out)
        return _TRAINED[key]

    return get


@pytest.fixture(scope="session")
def published(trained, tmp_path_factory):
    """A library holding the tiny pendulum and cartpole skills: ``(library, {env: SkillSet})``."""
    from skilllib import SkillLibrary

    lib = SkillLibrary(tmp_path_factory.mktemp("published"))
    skills = {}
    for env in ("pendulum", "cartpole"):
        _, exported = trained(env)
        version = lib.publish(exported, f"{env}/lts")
        skills[env] = lib.load(f"{env}/lts", version)
    return lib, skills
