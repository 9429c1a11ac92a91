"""Meta-policy entries of a skill library: load one against the skill set it was trained on."""

from __future__ import annotations

import json
from pathlib import Path

from meta.controllers import MasterController
from meta.envs import OBSERVATION
from skilllib.errors import ManifestError
from skilllib.store import SkillLibrary

__all__ = ["load_master", "load_master_export"]


def load_master(library: SkillLibrary, name: str, version, skills) -> MasterController:
    """The meta entry ``name@version`` as a :class:`MasterController` driving ``skills``.

    Refused with :class:`ManifestError` unless ``skills`` is the very library name, version and
    policy the meta-policy was trained on, and unless it observes today's meta observation
    (``meta.envs.OBSERVATION``; round-1 masters saw no start and no time).
    """
    manifest, blobs = library.read_files(name, version)
    label = f"{name}@{manifest['version']}"
    if manifest["kind"] != "meta":
        raise ManifestError(f"{label} is a {manifest['kind']} entry, not a meta-policy")
    return _master(label, manifest, blobs["policy.onnx"], skills)


def load_master_export(folder: str | Path, skills) -> MasterController:
    """A meta-policy from its export folder (``train_meta(out_dir=...)``), before publishing,
    with the same checks as :func:`load_master`."""
    folder = Path(folder)
    manifest = json.loads((folder / "export.json").read_text())
    if manifest.get("kind") != "meta":
        raise ManifestError(f"{folder} holds no meta-policy export")
    return _master(str(folder), manifest, (folder / "policy.onnx").read_bytes(), skills)


def check_trained_on(label: str, manifest: dict, skills) -> None:
    """Refuse (:class:`ManifestError`) a master whose manifest says it was trained on another
    skill set than ``skills``: another name, version or policy file. Every master loader (Table
    1's and the downstream tasks') runs this one check."""
    trained_on = manifest["skills"]
    got = (skills.name, skills.version, skills.manifest["files"]["policy.onnx"]["sha256"])
    want = (trained_on["name"], trained_on["version"], trained_on["policy_sha256"])
    if got != want:
        raise ManifestError(
            f"{label} was trained on skills {want[0]}@{want[1]}, not {got[0]}@{got[1]}"
            + ("" if got[:2] != want[:2] else " (same name and version, different policy file)")
        )


def _master(label: str, manifest: dict, policy: bytes, skills) -> MasterController:
    layout = manifest.get("observation", ["base", "goal"])
    if list(layout) != list(OBSERVATION):
        raise ManifestError(f"{label} observes {'+'.join(layout)}, not today's meta observation "
                            f"{'+'.join(OBSERVATION)}: retrain it (skilllib meta train)")
    check_trained_on(label, manifest, skills)
    return MasterController(policy, manifest["mode"], skills.num_skills, K=manifest["K"],
                            manifest=manifest)
