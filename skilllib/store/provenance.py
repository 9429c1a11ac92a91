"""What a result was made with: the installed versions of the packages that decide it."""

from __future__ import annotations

from importlib import metadata as importlib_metadata

__all__ = ["PACKAGES", "package_version", "package_versions"]

PACKAGES = ("skilllib", "torch", "gymnasium", "mujoco", "stable-baselines3", "onnx", "onnxruntime",
            "numpy", "scikit-learn")


def package_version(name: str) -> str:
    """The installed version of one package ("not installed" where absent)."""
    try:
        return importlib_metadata.version(name)
    except importlib_metadata.PackageNotFoundError:
        return "not installed"


def package_versions() -> dict[str, str]:
    """Installed versions of the packages that decide a result ("not installed" where absent)."""
    return {name: package_version(name) for name in PACKAGES}
