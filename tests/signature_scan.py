"""Which public signatures of a layer carry ``dict`` or ``object`` (issue 38: records cross the layers'
boundaries as dataclasses, not as strings in dicts)."""

from __future__ import annotations

import ast
from pathlib import Path

#: the names an annotation may not use in a public signature: a record is a dataclass; a collection keyed
#: by name (the characters' arrays) is a ``Mapping[str, X]`` of a typed X
LOOSE = {"dict", "Dict", "object", "Any"}
#: the methods whose business is JSON leaving or entering the process
JSON_METHODS = {"to_json", "from_json"}


def _loose(annotation: ast.expr | None) -> bool:
    if annotation is None:
        return False
    if isinstance(annotation, ast.Constant) and isinstance(annotation.value, str):  # a quoted annotation
        annotation = ast.parse(annotation.value, mode="eval").body
    return any(isinstance(n, ast.Name) and n.id in LOOSE for n in ast.walk(annotation))


def _function(node: ast.FunctionDef | ast.AsyncFunctionDef, where: str) -> list[str]:
    if node.name in JSON_METHODS:
        return []
    args = node.args
    params = [*args.posonlyargs, *args.args, *args.kwonlyargs, *filter(None, (args.vararg, args.kwarg))]
    bad = [a.arg for a in params if _loose(a.annotation)]
    if _loose(node.returns):
        bad.append("return")
    return [f"{where}:{node.lineno}: {node.name}({', '.join(bad)})"] if bad else []


def loose_signatures(path: Path, where: str) -> list[str]:
    """``file:line: name(params)`` of every public function, public method of a public class, and public
    field of a public class whose annotation names ``dict`` or ``object``."""
    tree = ast.parse(path.read_text())
    found = []
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not node.name.startswith("_"):
            found += _function(node, where)
        elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            for item in node.body:
                if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)) and (not item.name.startswith("_") or item.name == "__init__"):
                    found += _function(item, f"{where} {node.name}")
                elif isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
                    if not item.target.id.startswith("_") and _loose(item.annotation):
                        found.append(f"{where}:{item.lineno}: {node.name}.{item.target.id}")
    return found
