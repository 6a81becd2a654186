"""Optional dependencies (the package's extras), imported with one clear error.

    distributed = require("distributed", "batch", "blendsynth batch")

A missing extra is a ``BlendsynthError`` that names the feature, the module
and the install command, so the command line prints one line and exits 1 and
a host's script gets an exception it can show, never a bare
ModuleNotFoundError from deep inside.
"""

from __future__ import annotations

import importlib

from .errors import BlendsynthError

#: extra -> the modules it brings (pyproject.toml's optional-dependencies)
EXTRAS = {"batch": ("dask", "distributed"), "pyblish": ("pyblish",)}


class MissingExtraError(BlendsynthError):
    """An optional dependency is not installed."""


def require(module: str, extra: str, feature: str):
    """Import ``module`` (one of ``EXTRAS[extra]``) for ``feature``, or raise MissingExtraError."""
    try:
        return importlib.import_module(module)
    except ImportError as e:
        missing = getattr(e, "name", None) or module
        raise MissingExtraError(
            f"{feature} needs {missing!r}, which is not installed; install the {extra!r} extra: pip install 'blendsynth[{extra}]'"
        ) from None


def require_extra(extra: str, feature: str) -> None:
    """Every module of ``extra``, or MissingExtraError naming the first missing."""
    for module in EXTRAS[extra]:
        require(module, extra, feature)
