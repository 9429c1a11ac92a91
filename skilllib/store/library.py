"""A versioned, immutable, verifiable skill library on disk.

    <root>/<name>/<version>/manifest.json
    <root>/<name>/<version>/policy.onnx
    <root>/<name>/<version>/discriminator.onnx
    <root>/<name>/aliases.json          {"latest": 3, "stable": 2}
    <root>/<name>/.last_version         the highest version ever published (never reused)

Publishing is atomic and serialised across processes: under an exclusive ``flock`` on
``<root>/.lock`` the version folder is written in ``<root>/.staging/``, every file fsynced, then
renamed into place; the alias file is replaced atomically afterwards. A crash at any point
leaves either the complete version or none of it. ``latest`` always resolves to the highest
version present, so a crash between the rename and the alias update loses nothing.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import uuid
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from skilllib.errors import (
    IntegrityError,
    InvalidNameError,
    LibraryNotFoundError,
    ManifestError,
    ModelFormatError,
    ReadOnlyLibraryError,
    SkillLibraryError,
    VersionNotFoundError,
)
from skilllib.runtime import SkillSet
from skilllib.store.checks import (
    check_meta_io,
    check_onnx,
    fsync_dir,
    parse_reference,
    replace_atomically,
    sha256,
    validate_name,
)
from skilllib.store.manifests import (
    MANIFEST,
    MODEL_FILES,
    check_manifest,
    migrate,
    read_json,
    warn_on_other_simulator,
)
from skilllib.store.publish import exclusive_lock, stage_version

__all__ = ["SkillLibrary"]

ALIASES = "aliases.json"
LAST_VERSION = ".last_version"
STAGING = ".staging"
LOCK = ".lock"
EXPORT_FILE = "export.json"
_ALIAS = re.compile(r"^[a-z][a-z0-9._-]*$")


def _split_reference(name: str, version: int | str | None) -> tuple[str, int | str | None]:
    """``("pendulum/lts@3", None)`` -> ``("pendulum/lts", 3)``; a name without ``@`` as given."""
    if isinstance(name, str) and "@" in name:
        if version is not None:
            raise InvalidNameError(f"{name!r} names a version and version={version!r} another")
        return parse_reference(name)
    return name, version


class SkillLibrary:
    """A folder of named, versioned skill sets. ``read_only=True`` refuses every write."""

    def __init__(self, root: str | Path, read_only: bool = False, lock_timeout: float = 30.0):
        self.root = Path(root)
        self.read_only = read_only
        self.lock_timeout = float(lock_timeout)

    def __repr__(self) -> str:
        return f"SkillLibrary({str(self.root)!r}{', read_only=True' if self.read_only else ''})"

    # -- reading ------------------------------------------------------------------------------

    def require_root(self) -> None:
        """Raise :class:`LibraryNotFoundError` unless the library's root folder exists."""
        if not self.root.is_dir():
            why = "not a folder" if self.root.exists() else "no such folder"
            raise LibraryNotFoundError(f"no skill library at {str(self.root)!r}: {why}")

    def names(self) -> list[str]:
        """Every library name that has at least one version (the root must exist)."""
        self.require_root()
        found = []
        for dirpath, dirnames, _ in os.walk(self.root):
            dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
            here = Path(dirpath)
            if any(d.isdigit() and (here / d / MANIFEST).is_file() for d in dirnames):
                found.append(here.relative_to(self.root).as_posix())
            dirnames[:] = [d for d in dirnames if not d.isdigit()]
        return sorted(found)

    def versions(self, name: str) -> list[int]:
        """Published versions of ``name``, ascending."""
        folder = self.root / validate_name(name)
        if not folder.is_dir():
            return []
        return sorted(
            int(d.name) for d in folder.iterdir() if d.name.isdigit() and (d / MANIFEST).is_file()
        )

    def aliases(self, name: str) -> dict[str, int]:
        """The alias map of ``name``; ``latest`` is the highest version present."""
        path = self.root / validate_name(name) / ALIASES
        aliases = read_json(path, dict) if path.is_file() else {}
        bad = {k: v for k, v in aliases.items() if not (isinstance(v, int) and v > 0)}
        if bad:
            raise ManifestError(f"{path}: aliases must name version numbers, got {bad}")
        versions = self.versions(name)
        if versions:
            aliases["latest"] = versions[-1]
        return aliases

    def resolve(self, name: str, version: int | str | None = None) -> int:
        """The version number that ``version`` (None = latest, an int, or an alias) names;
        ``name`` may carry it as ``NAME@VERSION`` (then ``version`` must be None)."""
        name, version = _split_reference(name, version)
        versions = self.versions(name)
        if not versions:
            self.require_root()
            known = ", ".join(self.names()) or "none"
            raise VersionNotFoundError(f"no library named {name!r} in {self.root} (known: {known})")
        if version is None:
            return versions[-1]
        if isinstance(version, str) and version.isdigit():
            version = int(version)
        if isinstance(version, int):
            if version not in versions:
                raise VersionNotFoundError(
                    f"{name!r} has no version {version} (versions: {versions})"
                )
            return version
        aliases = self.aliases(name)
        if version not in aliases:
            raise VersionNotFoundError(
                f"{name!r} has no alias {version!r} (aliases: {sorted(aliases)})"
            )
        return int(aliases[version])

    def manifest(self, name: str, version: int | str | None = None) -> dict[str, Any]:
        """The checked manifest of one version."""
        name, version = _split_reference(name, version)
        number = self.resolve(name, version)
        path = self.root / name / str(number) / MANIFEST
        label = f"{name}@{number}"
        try:
            manifest = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise ManifestError(f"{label}: cannot read {MANIFEST}: {err}") from None
        if isinstance(manifest, dict):
            manifest = migrate(manifest)  # schema 1, in memory
        check_manifest(manifest, label, name, number)
        return manifest

    def read_files(self, name: str, version: int | str | None = None) -> tuple[dict, dict]:
        """``(manifest, {filename: bytes})`` of one version, every file's sha256 verified."""
        name, version = _split_reference(name, version)
        number = self.resolve(name, version)
        manifest = self.manifest(name, number)
        return manifest, self._read_verified(name, number, manifest)

    def _read_verified(self, name: str, number: int, manifest: dict,
                       check_format: bool = False) -> dict[str, bytes]:
        """Every file of one version, its size and sha256 checked against the manifest.

        The sha256 ties each file to the bytes that passed the full ONNX check at publish time,
        so loading skips that check (and the ``onnx`` import); ``check_format`` runs it again,
        as ``verify`` does.
        """
        label = f"{name}@{number}"
        folder = self.root / name / str(number)
        blobs = {}
        for filename, entry in manifest["files"].items():
            try:
                data = (folder / filename).read_bytes()
            except OSError as err:
                raise IntegrityError(f"{label}: cannot read {filename}: {err}") from None
            if len(data) != entry.get("size") or sha256(data) != entry.get("sha256"):
                raise IntegrityError(
                    f"{label}: {filename} does not match its manifest "
                    f"(size {len(data)} vs {entry.get('size')}, sha256 mismatch)"
                )
            if check_format:
                check_onnx(data, f"{label}: {filename}")
            blobs[filename] = data
        return blobs

    def load(
        self,
        name: str,
        version: int | str | None = None,
        intra_op_threads: int = 1,
        inter_op_threads: int = 1,
        seed: int | None = None,
    ) -> SkillSet:
        """Open one version as a :class:`SkillSet`, verifying the sha256 of every file read."""
        name, version = _split_reference(name, version)
        number = self.resolve(name, version)
        manifest = self.manifest(name, number)
        if manifest["kind"] != "skills":
            raise ManifestError(
                f"{name}@{number} is a {manifest['kind']} entry, not skills; load it with "
                f"meta.load_master(library, name, version, skills)"
            )
        blobs = self._read_verified(name, number, manifest)
        policy, discriminator = (blobs[f] for f in MODEL_FILES["skills"])
        warn_on_other_simulator(f"{name}@{number}", manifest)
        try:
            return SkillSet(manifest, policy, discriminator, intra_op_threads, inter_op_threads,
                            seed)
        except SkillLibraryError:
            raise
        except Exception as err:  # onnxruntime's own load errors
            if "external data" in str(err).lower():
                raise ModelFormatError(
                    f"{name}@{number}: a model refers to external data; refused ({err})"
                ) from None
            raise ModelFormatError(f"{name}@{number}: onnxruntime cannot load it: {err}") from None

    def verify(self, name: str, version: int | str | None = None) -> dict[str, Any]:
        """Check manifest, hashes, ONNX validity and I/O shapes; returns a summary or raises."""
        name, version = _split_reference(name, version)
        number = self.resolve(name, version)
        manifest = self.manifest(name, number)
        blobs = self._read_verified(name, number, manifest, check_format=True)
        if manifest["kind"] == "skills":
            self.load(name, number)
        else:
            check_meta_io(manifest, blobs["policy.onnx"])
        return {
            "name": name,
            "version": number,
            "kind": manifest["kind"],
            "files": {k: v["sha256"] for k, v in manifest["files"].items()},
            "ok": True,
        }

    # -- writing ------------------------------------------------------------------------------

    def _writable(self) -> None:
        if self.read_only:
            raise ReadOnlyLibraryError(f"{self} is read-only")

    def _locked(self):
        return exclusive_lock(self.root / LOCK, self.lock_timeout)

    def _next_version(self, name: str) -> int:
        last = self.root / name / LAST_VERSION
        recorded = 0
        if last.is_file():
            text = last.read_text().strip()
            if not text.isdigit():
                raise ManifestError(f"{last}: expected the last published version number, "
                                    f"got {text[:40]!r}")
            recorded = int(text)
        present = self.versions(name)
        return max([recorded, *present]) + 1

    def publish(self, source: str | Path, name: str, aliases: Iterable[str] = ()) -> int:
        """Publish a folder of exported files as the next version of ``name``; returns it.

        ``source`` holds ``export.json`` with ``policy.onnx`` and ``discriminator.onnx`` (from
        :func:`export.export_run` or ``skilllib export``) or a meta policy's files. A training
        run folder is exported first (``skilllib export RUN``): the store never imports torch.
        """
        self._writable()
        validate_name(name)
        aliases = [self._check_alias(a) for a in aliases]
        source = Path(source)
        if not (source / EXPORT_FILE).is_file():
            hint = (" it is a training run: export it first (skilllib export RUN --library ...)"
                    if (source / "config.json").is_file() else "")
            raise SkillLibraryError(f"{source} holds no exported skills ({EXPORT_FILE});{hint}")
        fields = read_json(source / EXPORT_FILE, dict)
        kind = fields.get("kind", "skills")
        if kind not in MODEL_FILES:
            raise ManifestError(f"{source / EXPORT_FILE}: unknown kind {kind!r}")
        blobs = {}
        for filename in MODEL_FILES[kind]:
            path = source / filename
            data = path.read_bytes() if path.is_file() else b""
            check_onnx(data, str(path))
            blobs[filename] = data
        return self._publish(name, fields, blobs, aliases)

    def copy_from(self, source: SkillLibrary, reference: str, aliases: Iterable[str] = (),
                  recipe: dict | None = None) -> int:
        """Publish a skills version of another library as the next version of the same name
        here; returns its number. Its files are read verified and its manifest keeps every
        figure, with ``copied_from`` (the source root, version and file hashes) added: so a
        version trained and checked in a scratch library is promoted without retraining.
        ``recipe`` replaces the manifest's recipe record (the one it was trained under moves to
        ``copied_from``): for a probe made the recipe, whose training config the caller has
        checked equal to the new recipe's (``skilllib library copy --as-recipe``).

        Meta entries are refused: a master names the skills version it drives, which is a
        version of its own library.
        """
        self._writable()
        aliases = [self._check_alias(a) for a in aliases]
        name, version = parse_reference(reference)
        manifest, blobs = source.read_files(name, version)
        if manifest["kind"] != "skills":
            raise ManifestError(
                f"{name}@{manifest['version']} in {source.root} is a {manifest['kind']} "
                f"entry: only skills versions are copied (a master names a skills version of "
                f"its own library; train it again there with skilllib meta ship)")
        if Path(source.root).resolve() == Path(self.root).resolve():
            raise SkillLibraryError(f"{name}@{manifest['version']}: source and target are the "
                                    f"same library {self.root}")
        fields = {k: v for k, v in manifest.items()
                  if k not in ("schema_version", "name", "version", "created", "files")}
        fields["copied_from"] = {
            "library": str(Path(source.root).resolve()), "name": name,
            "version": manifest["version"], "created": manifest["created"],
            "files": {f: e["sha256"] for f, e in manifest["files"].items()}}
        if recipe is not None:
            fields["copied_from"]["recipe"] = manifest.get("recipe")
            fields["recipe"] = recipe
        for filename, data in blobs.items():  # every publish runs the full checker
            check_onnx(data, f"{name}@{manifest['version']}/{filename} in {source.root}")
        return self._publish(name, fields, blobs, aliases)

    def _publish(self, name: str, fields: dict, blobs: dict[str, bytes], aliases: list[str]) -> int:
        with self._locked():
            staging = self.root / STAGING
            shutil.rmtree(staging, ignore_errors=True)  # only a crashed publish leaves it
            number = self._next_version(name)
            work = staging / uuid.uuid4().hex
            work.mkdir(parents=True)
            try:
                stage_version(work, name, number, fields, blobs)
            except BaseException:
                shutil.rmtree(staging, ignore_errors=True)
                raise
            target = self.root / name
            target.mkdir(parents=True, exist_ok=True)
            os.rename(work, target / str(number))
            fsync_dir(target)
            replace_atomically(target / LAST_VERSION, str(number).encode())
            self._write_aliases(name, {**self.aliases(name), **dict.fromkeys(aliases, number)})
            shutil.rmtree(staging, ignore_errors=True)
        return number

    def _check_alias(self, alias: str) -> str:
        if not isinstance(alias, str) or not _ALIAS.match(alias) or alias == "latest":
            raise InvalidNameError(
                f"alias {alias!r} must match [a-z][a-z0-9._-]* and not be 'latest'"
            )
        return alias

    def _write_aliases(self, name: str, aliases: dict[str, int]) -> None:
        aliases["latest"] = max(self.versions(name))
        data = json.dumps(dict(sorted(aliases.items())), indent=2).encode()
        replace_atomically(self.root / name / ALIASES, data)

    def migrate(self) -> list[str]:
        """Rewrite every older manifest in the current schema (:func:`manifests.migrate`: a
        schema-1 skills manifest gains its env spec), each replaced atomically; no model file
        and no figure changes. Returns the ``NAME@VERSION`` of each rewritten one."""
        self._writable()
        done = []
        with self._locked():
            for name in self.names():
                for number in self.versions(name):
                    path = self.root / name / str(number) / MANIFEST
                    old = read_json(path, dict)
                    new = migrate(old)
                    if new is old:
                        continue
                    check_manifest(new, f"{name}@{number}", name, number)
                    replace_atomically(path, json.dumps(new, indent=2, sort_keys=True).encode())
                    done.append(f"{name}@{number}")
        return done

    def set_alias(self, name: str, alias: str, version: int | str) -> None:
        """Point ``alias`` of ``name`` at an existing ``version``."""
        self._writable()
        self._check_alias(alias)
        with self._locked():
            number = self.resolve(name, version)
            self._write_aliases(name, {**self.aliases(name), alias: number})
