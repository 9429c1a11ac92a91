"""torch -> ONNX export of skill policies and discriminators, with parity checks."""

from export.onnx_graphs import (
    OPSET,
    BoxPolicyGraph,
    DiscretePolicyGraph,
    DiscriminatorGraph,
    to_onnx,
)
from export.skills import EXPORT_FILE, check_parity, export_run, export_trainer, package_versions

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
