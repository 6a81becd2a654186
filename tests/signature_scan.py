"""Which public signatures of a layer carry ``dict``, ``object`` or ``Any``, or say nothing (issue 38:
records cross the layers' boundaries as dataclasses, not as strings in dicts).

Loose is a name in ``LOOSE`` however it is spelt (``dict``, ``typing.Dict``, ``t.Any``), a quoted
annotation that names one, and a module-level alias of one (``Loose = dict``, ``Row = dict[str, Any]``,
``X: TypeAlias = ...``, ``type X = ...``), whether the module defines it or imports it from a module of
the package. An unannotated parameter (but ``self``/``cls``) or return (but ``__init__``'s) is loose too:
it is ``Any`` to the type checker.
"""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

#: the names an annotation may not use in a public signature: a record is a dataclass; a collection keyed
#: by name (the characters' arrays) is a ``Mapping[str, X]`` of a typed X
LOOSE = {"dict", "Dict", "object", "Any"}
#: the methods whose business is JSON leaving or entering the process
JSON_METHODS = {"to_json", "from_json"}
#: the package the scanned files belong to (``from blendsynth.x import Alias`` is looked up in it)
PACKAGE = "blendsynth"


def _parsed(annotation: ast.expr) -> ast.expr:
    if isinstance(annotation, ast.Constant) and isinstance(annotation.value, str):  # a quoted annotation
        return ast.parse(annotation.value, mode="eval").body
    return annotation


def _names(annotation: ast.expr) -> set[str]:
    """Every name an annotation uses: ``x`` of a ``Name`` and ``attr`` of an ``Attribute`` (``typing.Any``),
    looking inside quoted parts."""
    out: set[str] = set()
    for n in ast.walk(_parsed(annotation)):
        if isinstance(n, ast.Name):
            out.add(n.id)
        elif isinstance(n, ast.Attribute):
            out.add(n.attr)
        elif isinstance(n, ast.Constant) and isinstance(n.value, str) and n is not annotation:
            try:
                out |= _names(ast.parse(n.value, mode="eval").body)
            except SyntaxError:  # a Literal["..."], not an annotation
                pass
    return out


def _is_type_alias(annotation: ast.expr) -> bool:
    return (isinstance(annotation, ast.Name) and annotation.id == "TypeAlias") or (
        isinstance(annotation, ast.Attribute) and annotation.attr == "TypeAlias"
    )


def _alias_values(tree: ast.Module) -> dict[str, ast.expr]:
    """The module's aliases: ``X = <a type expression>``, ``X: TypeAlias = ...`` and ``type X = ...``."""
    out: dict[str, ast.expr] = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            if isinstance(node.value, (ast.Name, ast.Attribute, ast.Subscript, ast.BinOp)):  # not a call, a literal
                out[node.targets[0].id] = node.value
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and node.value is not None:
            if _is_type_alias(node.annotation):
                out[node.target.id] = node.value
        elif hasattr(ast, "TypeAlias") and isinstance(node, ast.TypeAlias):  # Python 3.12's ``type X = ...``
            out[node.name.id] = node.value
    return out


def _imported(tree: ast.Module, path: Path) -> dict[str, tuple[Path, str]]:
    """The names the module imports from a module of the package: local name -> (that module's file, its name)."""
    root = next((p for p in path.parents if p.name == PACKAGE), None)
    out: dict[str, tuple[Path, str]] = {}
    for node in tree.body:
        if not isinstance(node, ast.ImportFrom):
            continue
        parts = node.module.split(".") if node.module else []
        if node.level:
            base = path.parents[node.level - 1]
        elif root is not None and parts[:1] == [PACKAGE]:
            base, parts = root, parts[1:]
        else:
            continue
        file = _module_file(base.joinpath(*parts))
        out |= {a.asname or a.name: (file, a.name) for a in node.names}
    return out


def _module_file(target: Path) -> Path:
    return target / "__init__.py" if target.is_dir() else target.with_suffix(".py")


@cache
def loose_aliases(path: Path) -> frozenset[str]:
    """The names a module can use that stand for a loose type: its own aliases of one (an alias of such
    an alias too), those it imports from a module of the package, and ``typing``'s imported as another name."""
    if not path.is_file():
        return frozenset()
    tree = ast.parse(path.read_text())
    imported = _imported(tree, path)
    loose = {name for name, (file, original) in imported.items() if file != path and original in loose_aliases(file)}
    loose |= {  # ``from typing import Any as Whatever``
        a.asname
        for node in tree.body
        if isinstance(node, ast.ImportFrom) and node.module in ("typing", "typing_extensions")
        for a in node.names
        if a.asname and a.name in LOOSE
    }
    values = _alias_values(tree)
    while True:
        more = {name for name, value in values.items() if name not in loose and _names(value) & (LOOSE | loose)}
        if not more:
            return frozenset(loose)
        loose |= more


def _loose(annotation: ast.expr | None, aliases: frozenset[str]) -> bool:
    return annotation is not None and bool(_names(annotation) & (LOOSE | aliases))


def _function(node: ast.FunctionDef | ast.AsyncFunctionDef, where: str, aliases: frozenset[str], method: bool) -> list[str]:
    if node.name in JSON_METHODS:
        return []
    args = node.args
    params = [*args.posonlyargs, *args.args, *args.kwonlyargs, *filter(None, (args.vararg, args.kwarg))]
    static = any(isinstance(d, ast.Name) and d.id == "staticmethod" for d in node.decorator_list)
    bound = params[0] if method and not static and params and params[0].arg in ("self", "cls") else None
    bad = [a.arg for a in params if a is not bound and _loose(a.annotation, aliases)]
    bad += [f"{a.arg} unannotated" for a in params if a is not bound and a.annotation is None]
    if _loose(node.returns, aliases):
        bad.append("return")
    elif node.returns is None and node.name != "__init__":
        bad.append("return unannotated")
    return [f"{where}:{node.lineno}: {node.name}({', '.join(bad)})"] if bad else []


def loose_signatures(path: Path, where: str) -> list[str]:
    """``file:line: name(params)`` of every public function, public method of a public class, and public
    field of a public class whose annotation is loose or missing (see the module's docstring)."""
    tree = ast.parse(path.read_text())
    aliases = loose_aliases(path.resolve())
    found = []
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not node.name.startswith("_"):
            found += _function(node, where, aliases, method=False)
        elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            for item in node.body:
                if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)) and (not item.name.startswith("_") or item.name == "__init__"):
                    found += _function(item, f"{where} {node.name}", aliases, method=True)
                elif isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
                    if not item.target.id.startswith("_") and _loose(item.annotation, aliases):
                        found.append(f"{where}:{item.lineno}: {node.name}.{item.target.id}")
    return found


#: a record with more fields than this is built with keywords (issue 38 item 1)
MAX_POSITIONAL_FIELDS = 3


def _dataclass_keywords(decorator: ast.expr) -> dict[str, ast.expr] | None:
    """The keywords of a ``@dataclass`` / ``@dataclasses.dataclass`` decorator (``{}`` bare), None if it is another."""
    call = decorator if isinstance(decorator, ast.Call) else None
    target = call.func if call else decorator
    name = target.id if isinstance(target, ast.Name) else target.attr if isinstance(target, ast.Attribute) else ""
    if name != "dataclass":
        return None
    return {k.arg: k.value for k in call.keywords if k.arg} if call else {}


def _fields(node: ast.ClassDef) -> list[str]:
    """The dataclass fields a class declares (not its ``ClassVar``s)."""
    return [
        item.target.id
        for item in node.body
        if isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name) and "ClassVar" not in _names(item.annotation)
    ]


def positional_records(path: Path, where: str) -> list[str]:
    """``file:line: Name (n fields)`` of every dataclass with more than ``MAX_POSITIONAL_FIELDS`` fields
    that is not ``kw_only=True``: one built from a long positional list reads as a row of values."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if not isinstance(node, ast.ClassDef):
            continue
        for decorator in node.decorator_list:
            keywords = _dataclass_keywords(decorator)
            if keywords is None:
                continue
            kw_only = keywords.get("kw_only")
            fields = _fields(node)
            if len(fields) > MAX_POSITIONAL_FIELDS and not (isinstance(kw_only, ast.Constant) and kw_only.value is True):
                found.append(f"{where}:{node.lineno}: {node.name} ({len(fields)} fields)")
    return found
