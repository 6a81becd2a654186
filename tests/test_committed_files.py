"""No committed artefacts: every tracked file is source or docs, or a data file a named script makes.

A data file (a stage, an image, a generated schema, a benchmark's record) is committed only when
users or tests need it in the checkout and a script or test in the repository makes or checks it,
so it can be made again; it is named in MADE below with that script. Anything else tracked must be
a text file of a source or documentation kind. A log, a result or a stray copy fails the test.
"""

from __future__ import annotations

import fnmatch
import subprocess
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import pytest

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Made:
    """Tracked files matching `pattern` (a glob on the path from the root), made or checked by `by`."""

    pattern: str
    by: str
    why: str


#: The committed data files and what makes each. `by` must be tracked and mention the file's name
#: or its folder (as a path from the repository's root or from `by`'s own folder).
MADE = (
    Made(
        "sample_stages/*.usdc",
        "sample_stages/build_samples.py",
        "the sample characters and sculpts: the quick start's and the tests' inputs",
    ),
    Made("sample_stages/bad/*.usd?", "sample_stages/build_bad_data.py", "stages that must be refused (tests/test_bad_data.py)"),
    Made("sample_stages/bad/*.usd?", "sample_stages/build_samples.py", "the bad inputs built with the samples"),
    Made("sample_stages/bad/*.usdc", "sample_stages/build_skinned.py", "a skeleton that does not fit its character"),
    Made("sample_stages/skinned/*.usdc", "sample_stages/build_skinned.py", "the samples with rigs"),
    Made("sample_stages/textured/*.usda", "sample_stages/build_textured.py", "the samples wearing skins: the quick start's inputs"),
    Made("sample_stages/textured/tex/*.png", "sample_stages/build_textured.py", "their skins' textures"),
    Made("schemas/schema.usda", "schemas/generate.py", "the schema's source; its option block is written from options.py"),
    Made("src/blendsynth/_schemas/*.usda", "schemas/generate.py", "the codeless schema plugin the package ships"),
    Made("src/blendsynth/_schemas/*.json", "schemas/generate.py", "the codeless schema plugin the package ships"),
    Made("docs/images/contact_sheet_textured.png", "docs/pictures.sh", "the README's first picture"),
    Made("docs/images/composition.png", "docs/pictures.sh", "docs/reference.md's picture of the composition"),
    Made("docs/images/blender.png", "docs/blender_picture.py", "the README's picture of Blender"),
    Made("bench/results/quality.json", "bench/quality.py", "the quality benchmark's record, docs/quality.md's source"),
)

#: The kinds of file that are source or documentation, tracked as text.
TEXT_SUFFIXES = {".py", ".pyi", ".md", ".toml", ".sh", ".c", ".h", ".yaml", ".yml"}
#: Text files without one of those suffixes, by name (py.typed: PEP 561's marker, empty).
TEXT_NAMES = {".gitignore", "py.typed"}
#: Licence texts (LICENSE, LICENSE.ict, ...).
TEXT_PREFIXES = ("LICENSE",)


def is_text(data: bytes) -> bool:
    """Whether a file's bytes are UTF-8 text (no NUL, decodable)."""
    if b"\0" in data:
        return False
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return True


def is_source_kind(path: str, data: bytes) -> bool:
    """Whether a file is of a source or documentation kind: by its suffix or name, or a script with a shebang."""
    name = PurePosixPath(path).name
    if PurePosixPath(path).suffix in TEXT_SUFFIXES or name in TEXT_NAMES or name.startswith(TEXT_PREFIXES):
        return True
    return "." not in name and data.startswith(b"#!")


def mentions(maker_text: str, path: str, maker: str) -> bool:
    """Whether a maker's text names the file, or its folder from the root or from the maker's folder."""
    file = PurePosixPath(path)
    folder = file.parent
    names = {file.name, str(folder)}
    try:
        names.add(str(folder.relative_to(PurePosixPath(maker).parent)))
    except ValueError:
        pass
    return any(name not in ("", ".") and name in maker_text for name in names)


def problems(tracked: list[str], read) -> list[str]:
    """Every tracked file that is neither source or docs nor a data file a tracked script makes.

    tracked : the paths `git ls-files` lists; read : a path -> its bytes.
    """
    found = []
    used = set()
    for path in tracked:
        entries = [entry for entry in MADE if fnmatch.fnmatch(path, entry.pattern)]
        if not entries:
            data = read(path)
            if not is_source_kind(path, data):
                found.append(f"{path}: tracked, but no script makes it (name it in MADE with the script that does, or remove it)")
            elif not is_text(data):
                found.append(f"{path}: a {PurePosixPath(path).suffix or 'file'} that is not text")
            continue
        used.update(entries)
        for entry in entries:
            if entry.by not in tracked:
                found.append(f"{path}: made by {entry.by}, which is not a tracked file")
        if not any(entry.by in tracked and mentions(read(entry.by).decode("utf-8"), path, entry.by) for entry in entries):
            found.append(f"{path}: {', '.join(e.by for e in entries)} never names it or its folder")
    found += [f"MADE names {entry.pattern} ({entry.by}), which matches no tracked file" for entry in MADE if entry not in used]
    return found


def tracked_files() -> list[str]:
    """The checkout's tracked files, or a skip outside a git checkout (the installed wheel's tests)."""
    try:
        top = subprocess.run(["git", "rev-parse", "--show-toplevel"], cwd=ROOT, capture_output=True, text=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the committed files are checked in the repository only")
    if Path(top.stdout.strip()).resolve() != ROOT:
        pytest.skip(f"{ROOT} is inside another git repository ({top.stdout.strip()}), not a checkout of blendsynth")
    listed = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    return [name for name in listed.decode("utf-8").split("\0") if name and (ROOT / name).exists()]


def test_every_tracked_file_is_source_or_docs_or_made_by_a_named_script():
    tracked = tracked_files()
    assert problems(tracked, lambda path: (ROOT / path).read_bytes()) == []


FAKE = {
    "README.md": b"# a\n",
    ".ci/run": b"#!/usr/bin/env bash\nbash scripts/test.sh\n",
    "sample_stages/build_samples.py": b"# writes Ada.usdc next to this script\n",
    "sample_stages/Ada.usdc": b"PXR-USDC\0\0",
}


def fake_problems(extra: dict[str, bytes], drop: tuple[str, ...] = ()) -> list[str]:
    files = {path: data for path, data in {**FAKE, **extra}.items() if path not in drop}
    return [line for line in problems(sorted(files), files.__getitem__) if not line.startswith("MADE names")]


def test_a_committed_log_or_binary_that_no_script_makes_is_found():
    assert fake_problems({"sample_stages/Ada.usdc.txt": b"Wrote /home/someone/out\n", "out/x.npz": b"PK\3\4"}) == [
        "out/x.npz: tracked, but no script makes it (name it in MADE with the script that does, or remove it)",
        "sample_stages/Ada.usdc.txt: tracked, but no script makes it (name it in MADE with the script that does, or remove it)",
    ]


def test_a_source_file_that_is_not_text_is_found():
    assert fake_problems({"src/x.py": b"\0\1\2"}) == ["src/x.py: a .py that is not text"]


def test_a_data_file_whose_script_is_gone_or_does_not_name_it_is_found():
    assert fake_problems({}, drop=("sample_stages/build_samples.py",)) == [
        "sample_stages/Ada.usdc: made by sample_stages/build_samples.py, which is not a tracked file",
        "sample_stages/Ada.usdc: sample_stages/build_samples.py never names it or its folder",
    ]
    assert fake_problems({"sample_stages/build_samples.py": b"# writes nothing\n"}) == [
        "sample_stages/Ada.usdc: sample_stages/build_samples.py never names it or its folder"
    ]


def test_a_maker_that_names_the_folder_of_its_files_is_enough():
    assert mentions('os.path.join(HERE, "skinned", f"{name}.usdc")', "sample_stages/skinned/Ada.usdc", "sample_stages/build_skinned.py")
    assert mentions("writes docs/images/x.png", "docs/images/x.png", "docs/make.py")
    assert not mentions("writes nothing", "docs/images/x.png", "docs/make.py")
