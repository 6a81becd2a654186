"""``plugin-path`` and ``blender-extension``: blendsynth in other programs (a host's USD, Blender)."""

from __future__ import annotations

import argparse
import os
import sys

from ..errors import UsageError
from ..log import LOGGER


def plugin_path(args: argparse.Namespace) -> int:
    from ..stage.schema import schema_dir

    sys.stdout.write(schema_dir() + "\n")
    return 0


def blender_extension(args: argparse.Namespace) -> int:
    from ..hosts.blender.extension import build_extension

    if not args.output.strip():
        raise UsageError("argument --output: an empty path; name the folder the zip is written into")
    not_a_folder = next((p for p in _parents(args.output) if os.path.exists(p) and not os.path.isdir(p)), None)
    if not_a_folder is not None:  # bad usage (exit 2): --output names the folder the zip goes into
        where = "is a file" if not_a_folder == args.output else f"is inside {not_a_folder}, a file"
        raise UsageError(f"argument --output: {args.output!r} {where}; name the folder the zip is written into")
    path = build_extension(args.output)
    LOGGER.info(f"wrote {path}: in Blender 4.2+, Edit > Preferences > Get Extensions > Install from Disk")
    return 0


def _parents(path: str) -> list[str]:
    """``path`` and the folders above it, nearest first."""
    out = [path]
    while os.path.dirname(out[-1]) not in ("", out[-1]):
        out.append(os.path.dirname(out[-1]))
    return out


COMMANDS = {"plugin-path": plugin_path, "blender-extension": blender_extension}
