"""The subcommands that read one stage (or two): ``inspect``, ``validate``, ``diff``, and the pictures of
a result, ``bake`` and ``preview``."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Iterable

from ..log import LOGGER


def inspect(args: argparse.Namespace) -> int:
    from ..stage.inspect import format_text, inspect_stage
    from ..stage.validate import format_findings

    info = inspect_stage(args.stage, check=args.check)
    findings = info.findings
    text = format_text(info) + (format_findings(args.stage, findings) if findings is not None else "")
    sys.stdout.write(json.dumps(info.to_json(), indent=2) + "\n" if args.json else text)
    return 1 if findings and any(f.is_error for f in findings) else 0


def validate(args: argparse.Namespace) -> int:
    from ..stage.validate import format_findings, validate_stage

    findings = validate_stage(args.stage)
    sys.stdout.write(json.dumps([f.to_json() for f in findings], indent=2) + "\n" if args.json else format_findings(args.stage, findings))
    return 1 if any(f.is_error or args.strict for f in findings) else 0


def _into_folder(folder: str, source: str, make: Callable[[str], list[str]], names: Iterable[str]) -> list[str]:
    """Run ``make(staging_folder)`` and move what it wrote into ``folder``, all or nothing; ``names``
    the files it will write, refused before any work where one would overwrite a file it reads."""
    from ..outputs import OutputSet
    from ..stage.pictures import pictures_read_files

    with OutputSet(protected=pictures_read_files(source)) as out:
        out.add_folder(folder, "--out")
        out.expect_files(folder, names, "--out")
        made = make(out.staging_for(folder))
        out.commit()
    return [os.path.join(folder, os.path.basename(f)) for f in made]


def bake(args: argparse.Namespace) -> int:
    from ..outputs import bake_files
    from ..stage.pictures import ResultView, bake_stage

    names = bake_files([ms.rel_path for ms, *_ in ResultView(args.stage).meshes])
    for f in _into_folder(args.out, args.stage, lambda staging: bake_stage(args.stage, staging, args.resolution), names):
        LOGGER.info(f"wrote {f}")
    return 0


def preview(args: argparse.Namespace) -> int:
    from ..stage.pictures import preview_stage

    notes: list[str] = []

    def render(staging):
        made, more = preview_stage(args.stage, staging, args.size, compare=not args.no_compare)
        notes.extend(more)
        return made

    from ..outputs import PREVIEW_FILES

    files = _into_folder(args.out, args.stage, render, PREVIEW_FILES)
    for n in notes:
        LOGGER.info(f"note: {n}")
    for f in files:
        LOGGER.info(f"wrote {f}")
    return 0


def diff(args: argparse.Namespace) -> int:
    from ..stage.diff import diff_stages, format_diff

    d = diff_stages(args.a, args.b, args.tolerance, args.weight_tolerance)
    sys.stdout.write(json.dumps(d.to_json(), indent=2) + "\n" if args.json else format_diff(d))
    return 1 if d.differ else 0


COMMANDS = {"inspect": inspect, "validate": validate, "diff": diff, "bake": bake, "preview": preview}
