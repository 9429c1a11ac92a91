"""What a result was made with: the installed versions of the packages that decide it."""

from __future__ import annotations

from importlib import metadata as importlib_metadata

__all__ = ["PACKAGES", "package_versions"]

PACKAGES = ("skilllib", "torch", "gymnasium", "mujoco", "stable-baselines3", "onnx", "onnxruntime",
            "numpy", "scikit-learn")


def package_versions() -> dict[str, str]:
    """Installed versions of the packages that decide a result ("not installed" where absent)."""
    out = {}
    for name in PACKAGES:
        try:
            out[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out
