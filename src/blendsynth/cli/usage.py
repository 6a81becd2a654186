"""What argparse cannot check: the arguments of a parsed command line that do not go together,
refused as bad usage (exit 2) before any work.

``usage_problem(args)`` is the first such problem in one line, or None: too few training characters,
--json without --plan, options that contradict each other, and a --log-file that is a stage, an
image, a report or one of the files the command reads or writes.
"""

from __future__ import annotations

import argparse
import os

from .flags import options_from_args


def usage_problem(args: argparse.Namespace) -> str | None:
    """The first reason the parsed command line is bad usage, or None."""
    return _log_file_problem(args) or _training_problem(args) or _json_problem(args) or _options_problem(args)


def _training_problem(args: argparse.Namespace) -> str | None:
    training = getattr(args, "training", None)
    if training is not None and len(training) < 2:
        return f"argument --training: needs at least 2 training characters, got {len(training)}"
    return None


def _json_problem(args: argparse.Namespace) -> str | None:
    """synth, convert and batch print JSON only as a plan (their results are files; --report is the record)."""
    if hasattr(args, "plan") and getattr(args, "json", False) and not args.plan:
        return "argument --json: only with --plan (it prints the plan as JSON); for a record of the run, use --report FILE.json"
    return None


def _options_problem(args: argparse.Namespace) -> str | None:
    """Options that do not go together (--lock without --lock-mask): bad usage, known before any work."""
    from ..errors import InputError

    if not hasattr(args, "lock"):  # (the subcommands without the option flags)
        return None
    try:
        options_from_args(args)
    except InputError as e:
        return str(e)
    return None


#: --log-file is appended to: never a file blendsynth reads or writes as an asset.
_NOT_LOGS = (".usd", ".usda", ".usdc", ".usdz", ".json", ".png", ".exr", ".tif", ".tiff", ".jpg", ".jpeg")


#: The arguments a log file may not be: {argument: what its file is}.
_LOG_FILE_CLASHES = {
    "target": "an input (--target)",
    "training": "an input (--training)",
    "stage": "an input (the stage)",
    "stages": "an input (a recipe stage)",
    "a": "an input (A)",
    "b": "an input (B)",
    "output": "this command's output (--output)",
    "overlay": "this command's output (--overlay)",
    "report": "this command's output (--report)",
    "save_recipe": "this command's output (--save-recipe)",
}


def _same_file(path: str, file: str) -> str:
    """``path`` and how it is ``file``: "'x' is ", "'x' is a link to F, " or "'x' is the same file as F, "."""
    if os.path.abspath(path) == os.path.abspath(file):
        return f"{path!r} is "
    return f"{path!r} is {'a link to' if os.path.islink(path) else 'the same file as'} {file}, "


def _log_file_problem(args: argparse.Namespace) -> str | None:
    """Why ``--log-file`` cannot be appended to (a stage, an image, a report, one of the job's files), or None."""
    path = getattr(args, "log_file", None)
    if not path:
        return None
    if os.path.splitext(path)[1].lower() in _NOT_LOGS:
        return f"argument --log-file: {path!r} looks like a stage, image or report, not a log; name a .log or .txt file"
    named = []  # (what it is, the file as given)
    for key, what in _LOG_FILE_CLASHES.items():
        value = getattr(args, key, None)
        for file in [value] if isinstance(value, str) else list(value or []) if key in ("training", "stages") else []:
            named.append((what, file.split("=", 1)[-1].split(":/", 1)[0]))
    from ..outputs import same_file_in

    real = os.path.realpath(path)
    files = [file for _, file in named]
    for what, file in named:
        if file and same_file_in(file, {real}):  # (a hard link too: the log is appended to in place)
            return f"argument --log-file: {_same_file(path, file)}{what}; name another"
    if os.path.isdir(path):
        return f"argument --log-file: {path!r} is a folder; name a file in it"
    return _log_file_read(path, real, files, args)


def _log_file_read(path: str, real: str, stages: list[str], args: argparse.Namespace) -> str | None:
    """Why ``--log-file`` cannot be appended to because the command reads it: a layer of one of its
    stages or a file they name (a texture, a mask), or one of its image arguments; followed
    through links. (Every job's own plan checks again: ``outputs.command_files``.)"""
    from ..outputs import same_file_in

    for key in ("region_mask", "lock", "lock_mask"):
        value = getattr(args, key, None)
        if value and same_file_in(value, {real}):
            return f"argument --log-file: {_same_file(path, value)}an input (--{key.replace('_', '-')}); name another"
    if not os.path.exists(real):
        return None  # a new file: nothing reads it
    from ..stage.write import stage_files

    for stage in stages:
        used = stage_files(stage) if stage and os.path.isfile(stage) else {}
        same = same_file_in(real, used)
        if same is not None:
            return f"argument --log-file: {path!r} is {same} ({used[same]}), which the stage {stage} reads; name another"
    return None
