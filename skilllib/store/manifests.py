"""The manifest schema: the fields each kind of entry must have, their checks, the migration of
older manifests, and what loading a version warns about.

Schema 2 (this skilllib writes it): a skills manifest's ``env`` carries ``spec``, the
:class:`skilllib.envs.EnvSpec` its env is made from, and ``versions``, the gymnasium and
simulator versions it was trained with. Schema 1 (before specs travelled) is read by
:func:`migrate`, in memory, or rewritten once with ``skilllib library migrate``: its spec is its
preset's, with the horizon, features and discriminator dims the manifest records, so none of
its figures change.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

from skilllib.envs import ENVS, EnvSpec
from skilllib.errors import EnvSpecError, ManifestError
from skilllib.store.provenance import package_version

__all__ = ["MANIFEST", "MODEL_FILES", "REQUIRED", "SCHEMA_VERSION", "check_manifest", "migrate",
           "read_json", "warn_on_other_simulator"]

SCHEMA_VERSION = 2
READS = (1, 2)  # schema versions this skilllib reads (1 through migrate)
MANIFEST = "manifest.json"
MODEL_FILES = {"skills": ("policy.onnx", "discriminator.onnx"), "meta": ("policy.onnx",)}
REQUIRED = {
    "skills": (
        "schema_version", "name", "version", "created", "kind", "algorithm", "env", "N", "K",
        "train_mixes", "alpha", "reward", "p_transition", "relabel_fraction",
        "discriminator_input_dims", "feature_dims", "training", "package_versions", "metrics",
        "files",
    ),
    "meta": (
        "schema_version", "name", "version", "created", "kind", "mode", "task", "hold", "K",
        "horizon", "skills", "observation_space", "action_space", "training",
        "package_versions", "metrics", "files",
    ),
}


def read_json(path: Path, kind: type) -> Any:
    """The JSON value in ``path``, which must be a ``kind``; :class:`ManifestError` otherwise."""
    try:
        value = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ManifestError(f"{path}: cannot read it as JSON ({err})") from None
    if not isinstance(value, kind):
        raise ManifestError(f"{path}: expected a JSON {kind.__name__}, got "
                            f"{type(value).__name__}")
    return value


def _preset_simulator(manifest: dict[str, Any]) -> str | None:
    """The MuJoCo version a schema-1 manifest's env ran on (None for classic control)."""
    spec = ENVS.get((manifest.get("env") or {}).get("key"))
    if spec is None or spec.model_file is None:  # the presets' MuJoCo env has its own model
        return None
    return (manifest.get("package_versions") or {}).get("mujoco")


def migrate(manifest: dict[str, Any]) -> dict[str, Any]:
    """``manifest`` in schema 2 (a new dict; one already there is returned as it is).

    A schema-1 skills manifest gets ``env.spec`` (its preset with the horizon, features and
    discriminator dims it records) and ``env.versions``; a meta manifest only the number.
    Nothing else changes: no figure, no file hash.
    """
    if manifest.get("schema_version") != 1:
        return manifest
    out = {**manifest, "schema_version": SCHEMA_VERSION, "migrated_from_schema": 1}
    if manifest.get("kind") == "skills":
        label = f"{manifest.get('name')}@{manifest.get('version')}"
        try:
            spec = EnvSpec.from_manifest(manifest)
        except EnvSpecError as err:
            raise ManifestError(f"{label}: cannot migrate schema 1: {err}") from None
        gymnasium = (manifest.get("package_versions") or {}).get("gymnasium")
        out["env"] = {**manifest["env"], "spec": spec.to_json(),
                      "versions": {"gymnasium": gymnasium,
                                   "mujoco": _preset_simulator(manifest)}}
    return out


def check_manifest(manifest: Any, label: str, name: str, number: int) -> None:
    """Raise :class:`ManifestError` unless ``manifest`` is a complete schema-2 entry for
    ``name@number`` (its env spec readable, its files exactly its kind's)."""
    if not isinstance(manifest, dict):
        raise ManifestError(f"{label}: {MANIFEST} is not a JSON object")
    if manifest.get("schema_version") != SCHEMA_VERSION:
        raise ManifestError(
            f"{label}: unknown schema_version {manifest.get('schema_version')!r} "
            f"(this skilllib reads {', '.join(map(str, READS))})"
        )
    kind = manifest.get("kind")
    if kind not in REQUIRED:
        raise ManifestError(f"{label}: unknown kind {kind!r}")
    missing = [f for f in REQUIRED[kind] if f not in manifest]
    if missing:
        raise ManifestError(f"{label}: manifest is missing {', '.join(missing)}")
    if manifest["name"] != name or manifest["version"] != number:
        raise ManifestError(
            f"{label}: manifest says {manifest['name']}@{manifest['version']}"
        )
    if kind == "skills":
        env = manifest["env"]
        if not isinstance(env, dict) or "spec" not in env:
            raise ManifestError(f"{label}: its env records no spec (env.spec)")
        try:
            EnvSpec.from_json(env["spec"])
        except (EnvSpecError, TypeError) as err:
            raise ManifestError(f"{label}: env.spec: {err}") from None
    files = manifest["files"]
    expected = set(MODEL_FILES[kind])
    if not isinstance(files, dict) or set(files) != expected:
        raise ManifestError(f"{label}: manifest files must be exactly {sorted(expected)}")


def warn_on_other_simulator(label: str, manifest: dict[str, Any]) -> None:
    """Warn when a MuJoCo env's skills were trained with another MuJoCo than the installed one:
    a simulator release can change the dynamics, and a skill policy is a controller for the
    dynamics it was trained on (MuJoCo 4.1.0 moves the shipped HalfCheetah libraries' Table 1
    cells by up to 16 points against the 4.0.1 they were trained with)."""
    trained = ((manifest.get("env") or {}).get("versions") or {}).get("mujoco")
    if not trained or trained == "not installed":
        return
    installed = package_version("mujoco")
    if installed != trained:
        warnings.warn(f"{label} was trained with mujoco {trained}, and mujoco {installed} is "
                      f"installed: its skills may behave differently (pip install "
                      f"mujoco=={trained} restores the simulator they were trained on)",
                      RuntimeWarning, stacklevel=3)
