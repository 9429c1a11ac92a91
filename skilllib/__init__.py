"""skilllib: libraries of reusable RL skills (LTS and DIAYN), their ONNX store and runtime.

Importing this package loads only the runtime path (numpy, onnxruntime, gymnasium): the
training stack (torch, stable-baselines3) lives in ``skilllib.train`` and the command line in
``skilllib.cli``; both are imported on demand.
"""

from __future__ import annotations

from pathlib import Path

from skilllib.downstream import register_tasks
from skilllib.errors import (
    EnvSpecError,
    IntegrityError,
    InvalidInputError,
    InvalidNameError,
    LibraryNotFoundError,
    LockTimeoutError,
    ManifestError,
    MissingDependencyError,
    ModelFormatError,
    ReadOnlyLibraryError,
    SkillLibraryError,
    VersionNotFoundError,
)
from skilllib.runtime import SkillSet
from skilllib.store import SkillLibrary

__all__ = [
    "EnvSpecError",
    "IntegrityError",
    "InvalidInputError",
    "InvalidNameError",
    "LibraryNotFoundError",
    "LockTimeoutError",
    "ManifestError",
    "MissingDependencyError",
    "ModelFormatError",
    "ReadOnlyLibraryError",
    "SkillLibrary",
    "SkillLibraryError",
    "SkillSet",
    "VersionNotFoundError",
    "pretrained",
]

PRETRAINED_ROOT = Path(__file__).resolve().parent / "pretrained"


# the downstream tasks, as gymnasium.make("skilllib/HalfCheetahVelocitySchedule-v0") finds
# them (numpy and gymnasium only; registering is all this does)
register_tasks()


def pretrained() -> SkillLibrary:
    """The skill library shipped with the package, opened read-only."""
    return SkillLibrary(PRETRAINED_ROOT, read_only=True)
