"""The skill library's exceptions: one base, a specific type for each way things go wrong."""

from __future__ import annotations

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
    "SkillLibraryError",
    "VersionNotFoundError",
]


class SkillLibraryError(Exception):
    """Base of every error raised by the skill library store and runtime."""


class InvalidNameError(SkillLibraryError, ValueError):
    """A library name that is not a safe relative path of ``[a-z0-9._-]`` segments."""


class VersionNotFoundError(SkillLibraryError, LookupError):
    """A name, version or alias that does not exist."""


class IntegrityError(SkillLibraryError):
    """A file whose sha256 or size differs from its manifest."""


class ManifestError(SkillLibraryError):
    """A manifest that is missing fields, has an unknown schema, or disagrees with its models."""


class ModelFormatError(SkillLibraryError):
    """An ONNX file that is empty, truncated, not ONNX, or refers to external data."""


class InvalidInputError(SkillLibraryError, ValueError):
    """An observation or latent of the wrong shape, dtype or value."""


class LockTimeoutError(SkillLibraryError, TimeoutError):
    """The library's publish lock was not obtained within the timeout."""


class ReadOnlyLibraryError(SkillLibraryError, PermissionError):
    """A write to a library opened read-only (the shipped pretrained library)."""


class LibraryNotFoundError(SkillLibraryError, FileNotFoundError):
    """A library root (or a run folder to export) that does not exist."""


class MissingDependencyError(SkillLibraryError, ImportError):
    """An optional package a chosen feature needs (e.g. Ray for the ray executor) is missing."""


class EnvSpecError(SkillLibraryError, ValueError):
    """An env that cannot be made from its record: an id gymnasium does not know, a module that
    does not import, a changed model file, a dim out of range or a space the trainers refuse."""
