"""The code's shape, kept: no function longer than MAX_FUNCTION_LINES and no class longer than
MAX_CLASS_LINES (docstrings excluded) in any module of the package (issue 38: a long function is where
bugs hide; a class over 250 lines is a package waiting to be named)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parent.parent / "src" / "blendsynth"
#: Every module of the package is held to the limits (relative to src/blendsynth).
FILES = sorted(str(f.relative_to(SRC)) for f in SRC.rglob("*.py"))
MAX_FUNCTION_LINES = 60
MAX_CLASS_LINES = 250


def _docstring_lines(tree: ast.AST) -> set[int]:
    """The line numbers of every docstring (module, class, function) in ``tree``."""
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and ast.get_docstring(node) is not None:
            doc = node.body[0]
            lines.update(range(doc.lineno, doc.end_lineno + 1))
    return lines


def too_long(source: str, where: str) -> list[str]:
    """One line per function over MAX_FUNCTION_LINES or class over MAX_CLASS_LINES in ``source``
    (their lines from ``def``/``class`` to their end, docstrings excluded)."""
    tree = ast.parse(source)
    docs = _docstring_lines(tree)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            kind, most = "function", MAX_FUNCTION_LINES
        elif isinstance(node, ast.ClassDef):
            kind, most = "class", MAX_CLASS_LINES
        else:
            continue
        size = sum(1 for n in range(node.lineno, node.end_lineno + 1) if n not in docs)
        if size > most:
            found.append(f"{where}:{node.lineno}: {kind} {node.name} is {size} lines (at most {most})")
    return found


def test_the_package_has_modules_to_check():
    assert len(FILES) > 50 and "compose/composer.py" in FILES, FILES


@pytest.mark.parametrize("module", FILES)
def test_no_function_or_class_in_the_module_is_over_its_limit(module):
    found = too_long((SRC / module).read_text(), module)
    assert not found, "\n".join(found)


def test_the_checker_finds_a_long_function_and_a_long_class_but_not_their_docstrings():
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    doc = '    """' + "\n" * 100 + '    """'
    long_function = f"def f():\n{body}\n"
    documented = f"def g():\n{doc}\n" + "\n".join(f"    y{i} = {i}" for i in range(MAX_FUNCTION_LINES - 1)) + "\n"
    methods = "\n".join(f"    def m{i}(self):\n        return {i}\n" for i in range(MAX_CLASS_LINES // 3 + 1))
    assert too_long(long_function, "a.py") == [f"a.py:1: function f is {MAX_FUNCTION_LINES + 1} lines (at most {MAX_FUNCTION_LINES})"]
    assert too_long(documented, "b.py") == []  # 60 lines once the docstring is left out
    assert [line.split(": ")[1] for line in too_long(f"class C:\n{methods}", "c.py")] == [
        "class C is 252 lines (at most 250)"
    ]  # 84 two-line methods, 83 blank lines between
