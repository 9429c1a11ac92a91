"""Folders as bytes: how a Ray task gets the files it reads and gives back the files it writes.

A Ray cluster need not share a filesystem: a task's inputs (a run folder, or a few versions of a
skill library) travel to its worker as a tar archive in Ray's object store, and the folder it
writes travels back the same way, to be unpacked by the driver where the driver asked for it.
"""

from __future__ import annotations

import io
import json
import shutil
import tarfile
from dataclasses import dataclass
from pathlib import Path

__all__ = ["LibraryPart", "merge_into", "pack_folder", "pack_library_part", "unpack"]


@dataclass(frozen=True)
class LibraryPart:
    """Some versions of a skill library: what a task reads of it.

    ``refs`` are ``(name, version)`` pairs; a task given a ``LibraryPart`` as a read gets the
    path of a library root holding those versions (the library itself where the worker shares
    the driver's filesystem, a copy of just those versions on a Ray worker).
    """

    root: str
    refs: tuple[tuple[str, int], ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", str(self.root))
        object.__setattr__(self, "refs", tuple(sorted({(str(n), int(v)) for n, v in self.refs})))


def _archive(add) -> bytes:
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:gz") as tar:
        add(tar)
    return buffer.getvalue()


def pack_folder(folder: str | Path) -> bytes:
    """The folder's files as a gzipped tar archive (names relative to the folder)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"no folder {str(folder)!r} to send")
    return _archive(lambda tar: tar.add(folder, arcname="."))


def pack_library_part(part: LibraryPart) -> bytes:
    """The versions of ``part`` with their names' aliases, as a library root in an archive."""
    root = Path(part.root)

    def add(tar: tarfile.TarFile) -> None:
        names = sorted({name for name, _ in part.refs})
        for name in names:
            present = {v for n, v in part.refs if n == name}
            aliases_file = root / name / "aliases.json"
            if aliases_file.is_file():  # only the aliases whose versions travel
                aliases = {k: v for k, v in json.loads(aliases_file.read_text()).items()
                           if v in present}
                data = json.dumps(aliases, indent=2, sort_keys=True).encode()
                info = tarfile.TarInfo(f"{name}/aliases.json")
                info.size = len(data)
                tar.addfile(info, io.BytesIO(data))
            for version in sorted(present):
                folder = root / name / str(version)
                if not folder.is_dir():
                    raise FileNotFoundError(f"{name}@{version} is not in the library {root}")
                tar.add(folder, arcname=f"{name}/{version}")

    return _archive(add)


def unpack(data: bytes, folder: str | Path) -> Path:
    """Unpack an archive of :func:`pack_folder` or :func:`pack_library_part` into ``folder``
    (made if missing); returns the folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        tar.extractall(folder, filter="data")  # no links out, no absolute names
    return folder


def merge_into(data: bytes, folder: str | Path) -> Path:
    """Unpack ``data`` into ``folder`` (made if missing): staged beside it first, then each
    top-level entry moved in, replacing one of the same name; files already there and not in
    the archive (e.g. a recipe the driver wrote before the job) stay."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    staging = folder.with_name(f".{folder.name}.incoming")
    shutil.rmtree(staging, ignore_errors=True)
    unpack(data, staging)
    for entry in staging.iterdir():
        target = folder / entry.name
        if target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        entry.replace(target)
    staging.rmdir()
    return folder
