"""``plugin-path`` and ``blender-extension``: blendsynth in other programs (a host's USD, Blender)."""

from __future__ import annotations

import argparse
import sys

from ..log import LOGGER


def plugin_path(args: argparse.Namespace) -> int:
    from ..stage.schema import schema_dir

    sys.stdout.write(schema_dir() + "\n")
    return 0


def blender_extension(args: argparse.Namespace) -> int:
    from ..hosts.blender.extension import build_extension

    path = build_extension(args.output)
    LOGGER.info(f"wrote {path}: in Blender 4.2+, Edit > Preferences > Get Extensions > Install from Disk")
    return 0


COMMANDS = {"plugin-path": plugin_path, "blender-extension": blender_extension}
