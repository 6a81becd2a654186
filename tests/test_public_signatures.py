"""Records cross the layers as dataclasses (issue 38 item 2): no public signature of the job, the hosts,
the stage, the command line, the images or the composition takes or returns a ``dict``, an ``object`` or ``Any``."""

from __future__ import annotations

from pathlib import Path

import pytest
from signature_scan import loose_signatures, positional_records

SRC = Path(__file__).resolve().parent.parent / "src" / "blendsynth"
LAYERS = ["job", "hosts", "stage", "cli", "images", "compose"]
#: the layers whose records are built with keywords (issue 38 item 1: the composition's are its own)
RECORD_LAYERS = ["job", "hosts", "stage"]


def _files(layer: str) -> list[Path]:
    folder = SRC / layer
    return sorted(folder.rglob("*.py")) if folder.is_dir() else [folder.with_suffix(".py")]


@pytest.mark.parametrize("layer", LAYERS)
def test_no_public_signature_of_the_layer_takes_or_returns_a_dict_or_object(layer):
    files = _files(layer)
    assert all(f.exists() for f in files) and files, layer
    found = [line for f in files for line in loose_signatures(f, str(f.relative_to(SRC)))]
    assert not found, "\n".join(found)


def test_the_scan_finds_a_dict_in_a_return_a_parameter_and_a_field_but_not_a_typed_mapping(tmp_path):
    src = tmp_path / "m.py"
    src.write_text(
        "from typing import Any, Mapping\n"
        "def a(x: dict) -> int: ...\n"
        "def b(x: int) -> 'dict[str, Any]': ...\n"
        "def c(x: Mapping[str, int]) -> list[int]: ...\n"
        "def _private(x: dict) -> dict: ...\n"
        "class R:\n"
        "    data: object\n"
        "    names: Mapping[str, float]\n"
        "    def to_json(self) -> dict[str, Any]: ...\n"
    )
    assert loose_signatures(src, "m.py") == ["m.py:2: a(x)", "m.py:3: b(return)", "m.py:7: R.data"]


def test_the_scan_finds_loose_attributes_aliases_and_what_says_nothing(tmp_path):
    pkg = tmp_path / "blendsynth"
    pkg.mkdir()
    (pkg / "types.py").write_text("from typing import Any\nRow = dict[str, Any]\n")
    src = pkg / "m.py"
    src.write_text(
        "import typing\n"
        "from typing import TypeAlias\n"
        "from blendsynth.types import Row\n"
        "from .types import Row as Imported\n"
        "from typing import Any as Anything\n"
        "Loose = dict\n"
        "Looser = Loose | None\n"
        "Blob: TypeAlias = 'list[object]'\n"
        "Fine: TypeAlias = 'Mapping[str, float]'\n"
        "def a(x: typing.Dict[str, int]) -> int: ...\n"
        "def b(x: int) -> typing.Any: ...\n"
        "def c(x: Loose) -> Looser: ...\n"
        "def d(x: Blob, y: Row, z: Imported) -> Fine: ...\n"
        "def e(x, *args, **kwargs) -> int: ...\n"
        "def f(x: int): ...\n"
        "def h(x: Anything) -> int: ...\n"
        "class R:\n"
        "    rows: list[Row]\n"
        "    def __init__(self, x: int): ...\n"
        "    @classmethod\n"
        "    def make(cls, y) -> 'R': ...\n"
        "    @staticmethod\n"
        "    def g(self) -> int: ...\n"
    )
    assert loose_signatures(src, "m.py") == [
        "m.py:10: a(x)",
        "m.py:11: b(return)",
        "m.py:12: c(x, return)",
        "m.py:13: d(x, y, z)",
        "m.py:14: e(x unannotated, args unannotated, kwargs unannotated)",
        "m.py:15: f(return unannotated)",
        "m.py:16: h(x)",
        "m.py:18: R.rows",
        "m.py R:21: make(y unannotated)",
        "m.py R:23: g(self unannotated)",
    ]


@pytest.mark.parametrize("layer", RECORD_LAYERS)
def test_every_record_of_the_layer_with_more_than_three_fields_is_built_with_keywords(layer):
    found = [line for f in _files(layer) for line in positional_records(f, str(f.relative_to(SRC)))]
    assert not found, "records to declare @dataclass(kw_only=True):\n" + "\n".join(found)


def test_the_record_scan_finds_a_long_positional_record_but_not_a_keyword_or_a_short_one(tmp_path):
    src = tmp_path / "m.py"
    src.write_text(
        "import dataclasses\n"
        "from dataclasses import dataclass\n"
        "from typing import ClassVar\n"
        "@dataclass(frozen=True)\n"
        "class Long:\n"
        "    a: int\n    b: int\n    c: int\n    d: int = 0\n"
        "@dataclasses.dataclass\n"
        "class Bare:\n"
        "    a: int\n    b: int\n    c: int\n    d: int\n"
        "@dataclass(frozen=True, kw_only=True)\n"
        "class Keywords:\n"
        "    a: int\n    b: int\n    c: int\n    d: int\n"
        "@dataclass\n"
        "class Short:\n"
        "    a: int\n    b: int\n    c: int\n    NAMES: ClassVar[tuple[str, ...]] = ()\n"
    )
    assert positional_records(src, "m.py") == ["m.py:5: Long (4 fields)", "m.py:11: Bare (4 fields)"]
