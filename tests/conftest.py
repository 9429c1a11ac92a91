import pytest

from skilllib.config import SkillConfig


@pytest.fixture
def tiny():
    """A tiny but real training config: a few hundred env steps, small batches."""

    def make(**overrides) -> SkillConfig:
        fields = dict(
            total_steps=300,
            learning_starts=100,
            batch_size=32,
            n_envs=2,
            buffer_size=2000,
            tensorboard=False,
        )
        fields.update(overrides)
        return SkillConfig(**fields)

    return make
