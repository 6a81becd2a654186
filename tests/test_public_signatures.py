"""Records cross the layers as dataclasses (issue 38 item 2): no public signature of the job, the hosts,
the stage, the command line, the images or the composition takes or returns a ``dict``, an ``object`` or ``Any``."""

from __future__ import annotations

from pathlib import Path

import pytest
from signature_scan import loose_signatures

SRC = Path(__file__).resolve().parent.parent / "src" / "blendsynth"
LAYERS = ["job", "hosts", "stage", "cli", "images", "compose"]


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
