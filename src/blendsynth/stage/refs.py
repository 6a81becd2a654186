"""Stage arguments as users write them (``[NAME=]file[:/prim]``), and the inputs a result's provenance records."""

from __future__ import annotations

import os
from dataclasses import dataclass

from pxr import Tf, Usd

from ..errors import StageError


@dataclass(frozen=True, kw_only=True)
class StageRef:
    """A stage argument as the user wrote it: ``[NAME=]file`` plus an optional prim path."""

    text: str
    file: str
    prim: str | None
    name: str | None = None  # the character's name, when given as NAME=file

    @classmethod
    def parse(cls, text: str) -> StageRef:
        name = None
        eq = text.find("=")
        if eq > 0 and not os.path.exists(text) and "/" not in text[:eq] and os.sep not in text[:eq]:
            name, rest = text[:eq], text[eq + 1 :]
            if not Tf.IsValidIdentifier(name):
                raise StageError(f"{text}: {name!r} is not a valid character name (letters, digits and _, not starting with a digit)")
        else:
            rest = text
        cut = rest.find(":/")
        if cut > 0 and not os.path.exists(rest):
            return cls(text=text, file=rest[:cut], prim=rest[cut + 1 :], name=name)
        return cls(text=text, file=rest, prim=None, name=name)


def anchored_ref(text: str, at: str) -> str:
    """A stage argument rewritten for a file that will live at ``at``: its file relative
    to that file's folder (as USD anchors asset paths to their layer), name and prim kept."""
    ref = StageRef.parse(text)
    rel = os.path.relpath(os.path.realpath(ref.file), os.path.dirname(os.path.realpath(at)))
    rel = rel if rel.startswith("..") else f"./{rel}"
    return (f"{ref.name}=" if ref.name else "") + rel + (f":{ref.prim}" if ref.prim else "")


def find_recorded_input(text: str, result_path: str) -> str | None:
    """An input recorded in a result's provenance, found relative to the result's folder
    (where ``anchored_ref`` put it); an absolute path, or one recorded as typed by an older
    version, as given. None when it has moved."""
    ref = StageRef.parse(text)
    here = os.path.join(os.path.dirname(os.path.abspath(result_path)), ref.file)
    for cand in (here, ref.file) if not os.path.isabs(ref.file) else (ref.file,):
        if os.path.exists(cand):
            return cand + (f":{ref.prim}" if ref.prim else "")
    return None


def time_code(frame: float | None) -> Usd.TimeCode:
    """USD's default time for None, else that frame."""
    return Usd.TimeCode.Default() if frame is None else Usd.TimeCode(frame)
