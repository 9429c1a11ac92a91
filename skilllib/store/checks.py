"""Checks and file primitives of the skill library: names, hashes, fsynced writes, ONNX.

Kept apart from :mod:`skilllib.store.library` so the store reads as the protocol (publish, load,
verify) and this file as the rules it enforces.
"""

from __future__ import annotations

import hashlib
import os
import re
import uuid
from pathlib import Path
from typing import Any

from skilllib.errors import InvalidNameError, ManifestError, ModelFormatError

__all__ = ["check_meta_io", "check_onnx", "parse_reference", "sha256", "validate_name"]

_SEGMENT = re.compile(r"^[a-z0-9._-]+$")


def validate_name(name: Any) -> str:
    """Return ``name`` if it is a safe library name like ``pendulum/lts``, else raise.

    Segments are ``[a-z0-9._-]+``, not ``.`` or ``..``, not starting with a dot and not all
    digits (digits name versions).
    """
    if not isinstance(name, str) or not name:
        raise InvalidNameError(f"library name must be a non-empty string, got {name!r}")
    if "\x00" in name:
        raise InvalidNameError(f"library name {name!r} contains a NUL character")
    if name.startswith("/"):
        raise InvalidNameError(f"library name {name!r} must be relative, not start with '/'")
    for segment in name.split("/"):
        if segment in ("", ".", ".."):
            raise InvalidNameError(f"library name {name!r} has an empty, '.' or '..' segment")
        if not _SEGMENT.match(segment):
            raise InvalidNameError(
                f"library name {name!r}: segment {segment!r} has characters outside [a-z0-9._-]"
            )
        if segment.startswith(".") or segment.isdigit():
            raise InvalidNameError(
                f"library name {name!r}: segment {segment!r} may not start with '.' or be all digits"
            )
    return name


def parse_reference(reference: str) -> tuple[str, str | int | None]:
    """``"pendulum/lts@3"`` -> ``("pendulum/lts", 3)``; ``"x@stable"`` -> ``("x", "stable")``."""
    name, _, version = reference.partition("@")
    validate_name(name)
    if not version:
        return name, None
    return name, int(version) if version.isdigit() else version


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_synced(path: Path, data: bytes) -> None:
    with open(path, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def replace_atomically(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    write_synced(tmp, data)
    os.replace(tmp, path)
    fsync_dir(path.parent)


def check_onnx(data: bytes, label: str) -> None:
    """Raise :class:`ModelFormatError` unless ``data`` is a complete, self-contained ONNX model."""
    import onnx
    from google.protobuf.message import DecodeError

    if not data:
        raise ModelFormatError(f"{label} is empty")
    try:
        model = onnx.load_model_from_string(data)
    except (DecodeError, ValueError, RuntimeError) as err:
        raise ModelFormatError(f"{label} is not a readable ONNX model: {err}") from None
    tensors = list(model.graph.initializer)
    for node in model.graph.node:
        tensors += [a.t for a in node.attribute if a.HasField("t")]
    for tensor in tensors:
        if tensor.data_location == onnx.TensorProto.EXTERNAL or tensor.external_data:
            raise ModelFormatError(f"{label} refers to external data ({tensor.name!r}); refused")
    try:
        onnx.checker.check_model(model)
    except Exception as err:  # the checker raises its own ValidationError and others
        raise ModelFormatError(f"{label} is not a valid ONNX model: {err}") from None
    if not model.graph.node:
        raise ModelFormatError(f"{label} has an empty graph")


def check_meta_io(manifest: dict[str, Any], policy: bytes) -> None:
    """Raise :class:`ManifestError` unless a meta policy's I/O matches its manifest's spaces."""
    import onnxruntime as ort

    label = f"{manifest['name']}@{manifest['version']}"
    session = ort.InferenceSession(policy, providers=["CPUExecutionProvider"])
    inputs, outputs = session.get_inputs(), session.get_outputs()
    obs_dim = manifest["observation_space"]["shape"][0]
    space = manifest["action_space"]
    width = {"MultiDiscrete": lambda: len(space["nvec"]), "Discrete": lambda: 1}.get(
        space["type"], lambda: space["shape"][0])()
    if [x.name for x in inputs] != ["obs"] or list(inputs[0].shape[1:]) != [obs_dim]:
        raise ManifestError(f"{label}: meta policy input {inputs[0].shape} disagrees with "
                            f"obs_dim={obs_dim}")
    if [x.name for x in outputs] != ["action"] or list(outputs[0].shape[1:]) != [width]:
        raise ManifestError(f"{label}: meta policy output {outputs[0].shape} disagrees with "
                            f"the action space {space}")
