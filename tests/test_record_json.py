"""Every field of a record that leaves the process as JSON reaches its JSON: each ``to_json()`` lists its
keys by hand, so a field added to the dataclass without its key would silently never be written.

Read from the source (no import, no instance to build): a record's ``to_json`` and what it calls (its
own methods and properties, the module's functions) must read every field, ``self.<field>``; a
record without a ``to_json`` of its own that is a field of one (``JobReport.written: Written``) must
have each of its fields read there too. A field left out on purpose is in LEFT_OUT with its reason.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

SRC = Path(__file__).resolve().parent.parent / "src" / "blendsynth"

#: "module:Class.field" -> why the record's JSON does not carry it.
LEFT_OUT: dict[str, str] = {}


@dataclass
class Record:
    module: str
    name: str
    fields: list[str]
    node: ast.ClassDef

    @property
    def methods(self) -> dict[str, ast.FunctionDef]:
        return {n.name: n for n in self.node.body if isinstance(n, ast.FunctionDef)}


def _is_dataclass(node: ast.ClassDef) -> bool:
    for d in node.decorator_list:
        target = d.func if isinstance(d, ast.Call) else d
        if (isinstance(target, ast.Name) and target.id == "dataclass") or (
            isinstance(target, ast.Attribute) and target.attr == "dataclass"
        ):
            return True
    return False


def _fields(node: ast.ClassDef) -> list[str]:
    out = []
    for n in node.body:
        if isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name) and "ClassVar" not in ast.unparse(n.annotation):
            out.append(n.target.id)
    return out


def records(tree: ast.Module, module: str) -> dict[str, Record]:
    return {n.name: Record(module, n.name, _fields(n), n) for n in tree.body if isinstance(n, ast.ClassDef) and _is_dataclass(n)}


def reads(record: Record, functions: dict[str, ast.FunctionDef]) -> tuple[set[str], set[str]]:
    """What ``record.to_json`` and what it calls read: the ``self.`` attributes, and every attribute."""
    own, anything, seen = set(), set(), set()
    todo: list[ast.FunctionDef] = [record.methods["to_json"]]
    while todo:
        fn = todo.pop()
        if id(fn) in seen:
            continue
        seen.add(id(fn))
        for n in ast.walk(fn):
            if isinstance(n, ast.Attribute):
                anything.add(n.attr)
                if isinstance(n.value, ast.Name) and n.value.id == "self":
                    own.add(n.attr)
                    if n.attr in record.methods:
                        todo.append(record.methods[n.attr])
            elif isinstance(n, ast.Call) and isinstance(n.func, ast.Name):
                if n.func.id in functions:
                    todo.append(functions[n.func.id])
                if n.func.id in ("asdict", "fields") and n.args and ast.unparse(n.args[0]) == "self":
                    own |= set(record.fields)  # every field, by construction
    return own, anything


def unwritten(source: str, module: str) -> list[str]:
    """The fields of the module's JSON records that their ``to_json`` never reads, as "module:Class.field"."""
    tree = ast.parse(source)
    found = records(tree, module)
    functions = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}
    missing = []
    for rec in found.values():
        if "to_json" not in rec.methods:
            continue
        own, anything = reads(rec, functions)
        missing += [f"{module}:{rec.name}.{f}" for f in rec.fields if f not in own]
        annotations = [ast.unparse(n.annotation) for n in rec.node.body if isinstance(n, ast.AnnAssign)]
        for nested in found.values():
            if "to_json" in nested.methods or not any(nested.name in a.replace("[", " ").replace("|", " ").split() for a in annotations):
                continue
            missing += [f"{module}:{nested.name}.{f}" for f in nested.fields if f not in anything]
    return sorted(set(missing) - set(LEFT_OUT))


def test_every_field_of_a_record_with_a_to_json_reaches_its_json():
    missing = []
    for path in sorted(SRC.rglob("*.py")):
        text = path.read_text()
        if "def to_json" in text:
            missing += unwritten(text, str(path.relative_to(SRC)))
    assert missing == [], (
        "these fields never reach their record's to_json(): add their key, or list them in "
        f"tests/test_record_json.py's LEFT_OUT with the reason: {missing}"
    )


def test_a_field_added_without_its_key_is_found_and_one_read_through_a_helper_or_property_is_not():
    source = """
from dataclasses import dataclass

@dataclass
class Inner:
    a: int
    b: int

@dataclass(frozen=True)
class Outer:
    x: int
    inner: Inner
    y: int = 0
    forgotten: str = ""

    @property
    def doubled(self):
        return 2 * self.y

    def to_json(self):
        return {"x": self.x, "inner": _inner(self.inner), "y": self.doubled}

def _inner(inner):
    return {"a": inner.a}
"""
    assert unwritten(source, "m.py") == ["m.py:Inner.b", "m.py:Outer.forgotten"]


def test_left_out_fields_exist_and_say_why():
    for key, why in LEFT_OUT.items():
        module, name = key.split(":")
        cls, field = name.split(".")
        tree = ast.parse((SRC / module).read_text())
        assert field in records(tree, module)[cls].fields, key
        assert len(why.split()) >= 3, key
