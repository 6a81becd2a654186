"""The job's error lines in the artist's words: what Blender shows names what the artist chose.

The job (``blendsynth.job``) words its errors for the command line: the files it was given (here
the stages the add-on wrote into a temporary folder), "the target", and flags (``--lock``) or
option fields (``set_size``). ``artist_line`` says the same line with the panel's names: the
sculpt object, the training collection's character, the option's label in the panel.
"""

from __future__ import annotations

import os
import re
import tempfile
from typing import TYPE_CHECKING

from ...options import OptionSpec, specs

if TYPE_CHECKING:  # Blender's module: the host imports it, the words' tests do not
    import bpy

#: what the add-on's temporary folders start with (``tempfile.mkdtemp(prefix=...)``: operators, live)
WORK_PREFIX = "blendsynth-"
#: the flags that no panel option stands for (Blender's job always converts units, runs
#: without a memory limit of its own, at the default time): flag -> its words in the panel's
#: voice, for the job's lines that name it (the value Blender fixes is settings.FIXED_IN_BLENDER's)
UNOFFERED_FLAG_WORDS = {
    "--convert-units": "unit conversion (always on in Blender)",
    "--max-memory": "the memory allowed (75% of this machine's)",
    "--strict": "strict mode",
    "--time": "the frame",
    "--threads": "the threads",
}


def _work_folders() -> list[str]:
    """The temporary folder as the job may spell it (as given, and with its links resolved)."""
    here = tempfile.gettempdir()
    return sorted({here, os.path.realpath(here)}, key=len, reverse=True)


def _work_path() -> re.Pattern[str]:
    """A path inside one of the add-on's temporary folders, quoted or not, with the prim after it (``:/A/B``)."""
    folders = "|".join(re.escape(os.path.join(f, WORK_PREFIX)) for f in _work_folders())
    return re.compile(rf"(?P<q>['\"]?)(?:{folders})[^/\s'\"]*(?P<rest>/[^\s'\":]*)?(?P=q)(?P<prim>:/[\w/]+)?")


#: the sculpt and a collection's characters as Publish writes them beside the asset (``Hero.sculpt.usdc``,
#: ``Hero.training/Ada.usdc``), when a line is about a prim in them (their content, the artist's objects)
_PUBLISHED = re.compile(
    r"(?P<q>['\"]?)(?P<rest>[^\s'\":]*(?:\.sculpt\.usdc(?=['\"]?:/Sculpt\b)|\.training/[^\s'\":/]+\.usdc(?=['\"]?:/)))(?P=q)(?P<prim>:/[\w/]+)"
)


def _labels() -> dict[str, OptionSpec]:
    return {name: spec for _, name, _, spec in specs() if spec.label}


def _offered(flag: str) -> tuple[object, OptionSpec] | None:
    """(the default, the spec) of the option the panel offers for ``flag``, or None."""
    return next(((default, spec) for _, _, default, spec in specs() if flag in (spec.flag, *spec.aliases) and spec.label), None)


def _flag_words(flag: str) -> str:
    if flag in UNOFFERED_FLAG_WORDS:
        return UNOFFERED_FLAG_WORDS[flag]
    found = _offered(flag)
    return f"{found[1].label!r}" if found else flag.lstrip("-").replace("-", " ")


def _left_out(flag: str) -> str | None:
    """What "leave out ``flag``" is in the panel: a choice set back to its default's name, a switch
    turned off; None for a flag the panel has not."""
    found = _offered(flag)
    if found is None:
        return None
    default, spec = found
    if spec.choices and spec.choice_words and default in spec.choices:
        return f"set {spec.label!r} to {spec.choice_words[spec.choices.index(default)][0]}"
    return f"turn off {spec.label!r}" if isinstance(default, bool) else None


def _named(what: str, prim: str | None, chosen: str | None) -> str:
    """``what`` and, when the error is about a mesh of it other than ``chosen``, that mesh."""
    if not prim or prim.count("/") < 2:  # none, or the stage's root prim: the whole of it
        return what
    leaf = prim.rsplit("/", 1)[-1]
    return what if leaf == chosen else f"{what} (its mesh {leaf!r})"


def _chosen(match: re.Match[str], settings: bpy.types.PropertyGroup | None) -> str:
    """What the artist chose that the temporary file ``match`` holds."""
    rest = (match["rest"] or "").strip("/")
    parts = rest.split("/")
    prim = match["prim"][1:] if match["prim"] else None
    if rest.endswith("sculpt.usdc"):
        name = settings.sculpt.name if settings is not None and settings.sculpt is not None else None
        return _named(f"the sculpt {name!r}" if name else "the sculpt", prim, name)
    if len(parts) > 1 and parts[-2].endswith("training"):
        character = os.path.splitext(parts[-1])[0]
        collection = settings.training_collection if settings is not None else None
        of = f" of the collection {collection.name!r}" if collection is not None else ""
        return _named(f"the training character {character!r}{of}", prim, character)
    if parts[-1].endswith("training"):
        collection = settings.training_collection if settings is not None else None
        return f"the training collection {collection.name!r}" if collection is not None else "the training collection"
    return "the result" if rest else "blendsynth's working folder"


def artist_line(line: str, settings: bpy.types.PropertyGroup | None = None) -> str:
    """``line`` (the job's) with the add-on's temporary files (and the sculpt and characters Publish
    writes, where the line is about their prims) named by what the artist chose (``settings``:
    ``scene.blendsynth``), "the target" called the sculpt, and flags and option fields by their
    labels in the panel."""
    line = _work_path().sub(lambda m: _chosen(m, settings), line)
    line = _PUBLISHED.sub(lambda m: _chosen(m, settings), line)
    line = re.sub(r"^(the sculpt(?: '[^']*')?(?: \(its mesh '[^']*'\))?): the target\b", r"\1", line)  # (said once)
    line = re.sub(r"\bthe target\b", "the sculpt", line)
    line = re.sub(r"^(the training character '([^']*)'[^:]*): character '\2'", r"\1", line)
    line = re.sub(r"\bleave out (--[a-z][a-z0-9-]*)", lambda m: _left_out(m.group(1)) or m.group(0), line)
    line = re.sub(r"\bexpression ('[^'/]+/[^']+')", r"inbetween \1", line)  # a key named EXPR/INBETWEEN in Blender
    line = re.sub(r"(?<![\w-])--[a-z][a-z0-9-]*", lambda m: _flag_words(m.group(0)), line)
    labels = _labels()
    if labels:
        fields = "|".join(sorted(map(re.escape, labels), key=len, reverse=True))
        line = re.sub(rf"(?<![\w:./-])({fields}) must be", lambda m: f"{labels[m.group(1)].label!r} must be", line)
    return line


def live_failed_line(error: str, settings: bpy.types.PropertyGroup | None = None) -> str:
    """The panel's line for live's ``error``: "Live failed: " and the error in the artist's words,
    without the "live: " (or "blendsynth live failed: ") it starts with (said once)."""
    return "Live failed: " + re.sub(r"^(?:blendsynth )?live(?: failed)?: ", "", artist_line(error, settings))
