"""Which USD the add-on runs on: usd-core's ``pxr``, never Blender's own.

A real Blender 4.2 ships its own USD Python bindings (``pxr``, USD 24.05, for its USD hooks) in
its bundled site-packages, which comes first on ``sys.path``; Blender appends an extension's
site-packages at the end (``addon_utils._extension_sync_wheels``). A plain ``import pxr`` there
would load Blender's USD, older than the usd-core blendsynth needs (``UsdValidation`` came in
25.05). So before any module of the add-on imports ``pxr``, ``use_usd_core()`` loads the ``pxr``
package of the usd-core distribution the extension installed (found by ``importlib.metadata``,
not by ``sys.path``) under the name ``pxr``; every later ``from pxr import Usd`` resolves to it.
When a different ``pxr`` is imported already (another add-on loaded Blender's), two USDs cannot
share the name: it refuses in one line (decision 022).
"""

from __future__ import annotations

import importlib.metadata as metadata
import importlib.util
import os
import re
import sys
from types import ModuleType

#: the distribution whose ``pxr`` the add-on runs on
DISTRIBUTION = "usd-core"


def required_usd_core() -> str:
    """The usd-core versions blendsynth's own metadata (pyproject) requires: ``>=25.5``. (Read
    without ``packaging``, which Blender's Python need not have.)"""
    for text in metadata.requires("blendsynth") or []:
        found = re.match(r"\s*([A-Za-z0-9_.-]+)\s*([^;]*)", text)
        if found and re.sub(r"[-_.]+", "-", found[1]).lower() == DISTRIBUTION:
            return found[2].strip().replace(" ", "")
    return ""


def _numbers(version: str) -> tuple[int, ...]:
    return tuple(int(p) for p in re.findall(r"\d+", version)[:3])


def _old(version: str) -> bool:
    """Whether usd-core ``version`` is older than a ``>=`` bound blendsynth requires."""
    least = re.search(r">=\s*([\d.]+)", required_usd_core())
    return least is not None and _numbers(version) < _numbers(least[1])


def _pxr_folder() -> str | None:
    """The ``pxr`` package folder of the installed usd-core, or None when there is none."""
    try:
        dist = metadata.distribution(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return None
    if _old(dist.version):
        return None  # too old: as if there were none
    init = next((f for f in dist.files or [] if str(f).replace(os.sep, "/") == "pxr/__init__.py"), None)
    return None if init is None else os.path.dirname(str(dist.locate_file(init)))


def _found(module: ModuleType) -> str:
    """Which USD ``module`` (a ``pxr`` package) is, in words: its folder and, once loaded, its version."""
    where = os.path.dirname(getattr(module, "__file__", None) or "?")
    usd = getattr(module, "Usd", None)
    version = getattr(usd, "GetVersion", None)
    return f"the USD {'.'.join(map(str, version()))} at {where}" if callable(version) else f"the USD at {where}"


def usd_core_refusal() -> str | None:
    """The one line refusing to run on another USD than usd-core's, else None (usd-core's ``pxr``
    is then ``sys.modules['pxr']``, imported from its own folder whatever ``sys.path`` says)."""
    want = f"blendsynth needs usd-core {required_usd_core()}".rstrip()
    folder = _pxr_folder()
    loaded = sys.modules.get("pxr")
    if folder is None:
        found = _found(loaded) if loaded is not None else "none"
        return f"{want}, which is not installed here (found {found}): reinstall the blendsynth extension"
    if loaded is not None:
        if os.path.realpath(os.path.dirname(loaded.__file__ or "")) == os.path.realpath(folder):
            return None
        return (
            f"{want}, but another add-on loaded {_found(loaded)} first: disable the add-ons that use USD, "
            "restart Blender and enable blendsynth first"
        )
    spec = importlib.util.spec_from_file_location("pxr", os.path.join(folder, "__init__.py"), submodule_search_locations=[folder])
    if spec is None or spec.loader is None:
        return f"{want}, but its pxr at {folder} cannot be imported: reinstall the blendsynth extension"
    module = importlib.util.module_from_spec(spec)
    sys.modules["pxr"] = module
    spec.loader.exec_module(module)
    return None


def use_usd_core() -> None:
    """Make usd-core's ``pxr`` the one every ``import pxr`` gets; an ImportError (one line, which
    Blender shows as the reason the add-on could not be enabled) when another USD came first."""
    refused = usd_core_refusal()
    if refused:
        raise ImportError(refused)
