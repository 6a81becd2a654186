"""Which modules of the package import what: the layers' tests (pxr under stage/ only, bpy under blender/ only)."""

from __future__ import annotations

import ast
import os
from collections.abc import Callable
from pathlib import Path


def importers(package: str, allowed: str, imports: Callable[[str], bool]) -> list[str]:
    """``module.py:line`` of every absolute import that ``imports(name)`` matches, outside the
    package's folder ``allowed`` (a path under the package, e.g. ``hosts/blender``; an import inside a
    function counts too)."""
    offenders = []
    for folder, _, files in os.walk(package):
        rel = os.path.relpath(folder, package)
        if rel == allowed or rel.startswith(allowed + os.sep):
            continue
        for f in (f for f in files if f.endswith(".py")):
            path = os.path.join(folder, f)
            for node in ast.walk(ast.parse(Path(path).read_text())):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and not node.level:
                    names = [node.module or ""]
                else:
                    continue
                if any(imports(n) for n in names):
                    offenders.append(f"{os.path.relpath(path, package)}:{node.lineno}")
    return offenders
