"""Meta-policy entries of a skill library: load one against the skill set it was trained on."""

from __future__ import annotations

from meta.controllers import MasterController
from skilllib.errors import ManifestError
from skilllib.store import SkillLibrary

__all__ = ["load_master"]


def load_master(library: SkillLibrary, name: str, version, skills) -> MasterController:
    """The meta entry ``name@version`` as a :class:`MasterController` driving ``skills``.

    Refused with :class:`ManifestError` unless ``skills`` is the very library name, version and
    policy the meta-policy was trained on.
    """
    manifest, blobs = library.read_files(name, version)
    label = f"{name}@{manifest['version']}"
    if manifest["kind"] != "meta":
        raise ManifestError(f"{label} is a {manifest['kind']} entry, not a meta-policy")
    trained_on = manifest["skills"]
    got = (skills.name, skills.version, skills.manifest["files"]["policy.onnx"]["sha256"])
    want = (trained_on["name"], trained_on["version"], trained_on["policy_sha256"])
    if got != want:
        raise ManifestError(
            f"{label} was trained on skills {want[0]}@{want[1]}, not {got[0]}@{got[1]}"
            + ("" if got[:2] != want[:2] else " (same name and version, different policy file)")
        )
    return MasterController(blobs["policy.onnx"], manifest["mode"], skills.num_skills,
                            K=manifest["K"], manifest=manifest)
