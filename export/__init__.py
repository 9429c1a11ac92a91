"""torch -> ONNX export of skill policies, discriminators and masters, with parity checks, and
the shipping workflows that train, export, measure and publish library entries
(:mod:`export.ship`).

Attributes load their module on first use: ``import export.ship`` for its constants costs no
torch import until a job runs.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "EXPORT_FILE",
    "OPSET",
    "BoxPolicyGraph",
    "DiscretePolicyGraph",
    "DiscriminatorGraph",
    "check_parity",
    "export_run",
    "export_trainer",
    "package_versions",
    "to_onnx",
]

_WHERE = {"OPSET": "onnx_graphs", "BoxPolicyGraph": "onnx_graphs",
          "DiscretePolicyGraph": "onnx_graphs", "DiscriminatorGraph": "onnx_graphs",
          "to_onnx": "onnx_graphs", "EXPORT_FILE": "skills", "check_parity": "skills",
          "export_run": "skills", "export_trainer": "skills", "package_versions": "skills"}


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'export' has no attribute {name!r}")
    return getattr(importlib.import_module(f"export.{_WHERE[name]}"), name)
