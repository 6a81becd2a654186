"""What ``blendsynth validate`` finds: one record per problem, the same for the command line's text and
JSON, the publishing steps and UsdValidation's error records."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from .layer_data import JSONObject

Severity = Literal["error", "warning"]


@dataclass(frozen=True, kw_only=True)
class Finding:
    """One problem on a stage.

    severity : "error" (``validate`` exits 1) or "warning" (only with ``--strict``)
    check : which check found it ("mesh", "blendshapes", "UsdValidation:<name>", ...)
    file : the stage's file, as given
    prim : the prim it is about ("/" for the stage as a whole)
    message : what is wrong, and what to do where the check knows
    """

    severity: Severity
    check: str
    file: str
    prim: str
    message: str

    @property
    def where(self) -> str:
        """``file:/prim``, as messages name places."""
        return f"{self.file}:{self.prim}"

    @property
    def is_error(self) -> bool:
        return self.severity == "error"

    def to_json(self) -> JSONObject:
        """What ``validate --json`` prints for it (and ``inspect --check --json`` under "findings")."""
        return {"severity": self.severity, "check": self.check, "where": self.where, "message": self.message}

    def line(self) -> str:
        """The line ``validate`` prints for it."""
        return f"{self.severity}: {self.where}: {self.message} [{self.check}]"


def error(check: str, file: str, prim: str, message: str) -> Finding:
    return Finding(severity="error", check=check, file=file, prim=prim, message=message)


def warning(check: str, file: str, prim: str, message: str) -> Finding:
    return Finding(severity="warning", check=check, file=file, prim=prim, message=message)
