"""Publishing's two primitives: the library's exclusive lock across processes, and one
version staged complete (ONNX metadata stamped, every file fsynced, validated as a loader will)
before the rename that makes it visible."""

from __future__ import annotations

import fcntl
import json
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path

from skilllib.errors import LockTimeoutError
from skilllib.runtime import SkillSet
from skilllib.store.checks import check_meta_io, fsync_dir, sha256, write_synced
from skilllib.store.manifests import MANIFEST, MODEL_FILES, SCHEMA_VERSION, check_manifest

__all__ = ["exclusive_lock", "stage_version"]


@contextmanager
def exclusive_lock(path: Path, timeout: float) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``path`` (made, with its folder, where missing), waiting
    at most ``timeout`` seconds: :class:`LockTimeoutError` past it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    deadline = time.monotonic() + timeout
    try:
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    raise LockTimeoutError(
                        f"could not lock {path} within {timeout:g} s") from None
                time.sleep(0.005)
        try:
            yield
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def stage_version(work: Path, name: str, number: int, fields: dict,
                  blobs: dict[str, bytes]) -> dict:
    """Write one complete, fsynced version folder into ``work``; returns its manifest."""
    import onnx

    meta = {"library": name, "version": number, "N": fields.get("N"),
            "K": fields.get("K"), "algorithm": fields.get("algorithm"),
            "kind": fields.get("kind", "skills")}
    files = {}
    for filename, data in blobs.items():
        model = onnx.load_model_from_string(data)
        del model.metadata_props[:]
        for key, value in meta.items():
            model.metadata_props.add(key=key, value=str(value))
        data = model.SerializeToString()
        write_synced(work / filename, data)
        files[filename] = {"sha256": sha256(data), "size": len(data)}
    manifest = {
        **fields,
        "schema_version": SCHEMA_VERSION,
        "name": name,
        "version": number,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "files": files,
    }
    check_manifest(manifest, f"{name}@{number}", name, number)
    # validate the whole version as a loader will, before it becomes visible
    written = [(work / f).read_bytes() for f in MODEL_FILES[manifest["kind"]]]
    if manifest["kind"] == "skills":
        SkillSet(manifest, *written)
    else:
        check_meta_io(manifest, written[0])
    write_synced(work / MANIFEST, json.dumps(manifest, indent=2, sort_keys=True).encode())
    fsync_dir(work)
    return manifest
