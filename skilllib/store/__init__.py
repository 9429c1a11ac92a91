"""The skill library on disk: names and files (:mod:`.checks`), the manifest schema
(:mod:`.manifests`), publishing's lock and staging (:mod:`.publish`) and the versioned store
itself (:class:`SkillLibrary`, :mod:`.library`)."""

from __future__ import annotations

from skilllib.store.checks import parse_reference, validate_name
from skilllib.store.library import SkillLibrary
from skilllib.store.manifests import SCHEMA_VERSION, migrate

__all__ = ["SCHEMA_VERSION", "SkillLibrary", "migrate", "parse_reference", "validate_name"]
