"""The flags the subcommands share, declared once, and what a parsed command line gives the library.

One flag per option of the table in ``blendsynth.options`` (``add_option_flags``), the job's own flags
from ``RunFlags`` and the ones every subcommand takes (``JOB_FLAGS``, ``add_flags``), the argparse
types that refuse a bad value as bad usage (exit 2) before any work, and back again: ``run_flags``,
``options_from_args``.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable
from typing import Any, TypeVar

from ..options import JobOptions, OptionSpec, RunFlags, SynthOptions, check_value, shown_default, specs, whole_number

T = TypeVar("T")
#: A flag's declaration: (its option strings, the keywords of ``add_argument``).
Flag = tuple[tuple[str, ...], dict[str, Any]]


def job_arguments(parser: argparse.ArgumentParser, *, target: str, output: str) -> None:
    """What synth and watch both take: the sculpt, the training characters, the result, the options."""
    parser.add_argument("--target", required=True, metavar="SCULPT.usd[:/Prim]", help=target)
    parser.add_argument(
        "--training",
        required=True,
        nargs="+",
        action="extend",  # --training A --training B: both
        metavar="CHAR.usd[:/Prim]",
        help="two or more training characters, same topology as the target (the flag may be repeated); NAME=CHAR.usd names one (default: its root prim, or its file's stem where root prims share a name)",
    )
    parser.add_argument("--output", required=True, type=stage_file, metavar="NEW.usdc", help=output)
    parser.add_argument(
        "--name",
        type=prim_name,
        help="root prim name of the result: letters, digits and _, not starting with a digit (default: the output file's name)",
    )
    add_option_flags(parser)
    add_flags(parser, "time", "threads")


def stage_file(text: str) -> str:
    """A stage blendsynth writes (argparse type): .usdc, .usda or .usd, known before any work."""
    from ..outputs import not_a_stage_name

    if os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"{text!r} is a folder; name a file in it (NEW.usdc)")
    if not_a_stage_name(text):
        raise argparse.ArgumentTypeError(f"{text!r} must end in .usdc, .usda or .usd")
    return text


def prim_name(text: str) -> str:
    """A USD prim name (argparse type): refused, not silently rewritten ('1 bad/name' became '__bad_name')."""
    import re

    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", text):
        raise argparse.ArgumentTypeError(f"{text!r} is not a prim name: use letters, digits and _, not starting with a digit")
    return text


def non_negative(text: str) -> float:
    """A finite number >= 0 (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text!r}") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return value


def ranged_int(lo: int, hi: int) -> Callable[[str], int]:
    """An argparse type: a whole number from ``lo`` to ``hi``."""
    return _argparse_type(whole_number(lo, hi))


def _argparse_type(parse: Callable[[str], T]) -> Callable[[str], T]:
    """An argparse type from a parser of ``blendsynth.options`` (its ValueError is bad usage: exit 2)."""

    def convert(text: str) -> T:
        try:
            return parse(text)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None

    convert.__name__ = getattr(parse, "__name__", "value")
    return convert


def _checked(py_type: type, name: str, spec: OptionSpec) -> Callable[[str], Any]:
    """argparse type: parse, then the option's own check (a bad value is bad usage: exit 2)."""

    def convert(text: str) -> Any:
        try:
            value = py_type(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a {'whole number' if py_type is int else 'number'}, got {text!r}") from None
        bad = check_value(name, spec, value)
        if bad:
            raise argparse.ArgumentTypeError(bad)
        return value

    convert.__name__ = py_type.__name__
    return convert


def add_option_flags(parser: argparse.ArgumentParser) -> None:
    """One flag per option of the table in ``blendsynth.options``."""
    for _, name, default, spec in specs():
        if not spec.flag:
            continue
        shown = shown_default(default, spec).strip("`")
        said = "(default" in spec.help  # the help says its default in its own words already
        kw: dict[str, Any] = dict(dest=name, default=default, help=spec.help if said else f"{spec.help} (default {shown})")
        if isinstance(default, bool):
            kw["action"] = "store_true"
        elif spec.list_of:
            kw.update(nargs="+", metavar=spec.metavar)
        elif spec.choices:
            kw.update(choices=spec.choices, metavar=spec.metavar)
        else:
            kw.update(type=_checked(type(default), name, spec) if default is not None else str, metavar=spec.metavar)
        parser.add_argument(spec.flag, *spec.aliases, **kw)


def options_from_args(args: argparse.Namespace) -> tuple[SynthOptions, JobOptions]:
    """The two option sets of a parsed ``synth`` command line."""

    def given(cls: type) -> dict[str, Any]:
        return {name: getattr(args, name) for _, name, _, spec in specs(cls) if spec.flag}

    return SynthOptions(**given(SynthOptions)), JobOptions(**given(JobOptions))


def confinement(parser: argparse.ArgumentParser) -> None:
    """--output-root DIR | --allow-any-output: where a recipe may write (convert, batch)."""
    g = parser.add_mutually_exclusive_group()
    g.add_argument(
        "--output-root",
        metavar="DIR",
        help="recipes may write only inside DIR (default: each inside the folder of the layer that authors its output)",
    )
    g.add_argument("--allow-any-output", action="store_true", help="let recipes write wherever their outputs point (trusted stages only)")


def _run_flag(default: Any, spec: OptionSpec) -> Flag:
    """The argparse declaration of one ``RunFlags`` field."""
    if spec.flag is None:
        raise TypeError(f"a RunFlags field without a flag: {spec}")
    if isinstance(default, bool):
        return (spec.flag,), dict(action="store_true", help=spec.help)
    if spec.parse is None:
        raise TypeError(f"a RunFlags field that is not a switch needs a parse: {spec}")
    return (spec.flag,), dict(type=_argparse_type(spec.parse), metavar=spec.metavar, help=spec.help.replace("%", "%%"))


#: The flags that mean the same wherever they appear, declared once: {name: (option strings, add_argument
#: keywords)}; each subcommand names the ones it takes (``add_flags``). The job's own (--time, --strict,
#: --max-memory, --threads) come from ``RunFlags``, where the Python API gets them too.
JOB_FLAGS: dict[str, Flag] = {name: _run_flag(default, spec) for _, name, default, spec in specs(RunFlags)} | {
    "plan": (
        ("--plan",),
        dict(
            action="store_true",
            help=(
                "print the job as it would run and write nothing: characters and their files, expressions and inbetweens with "
                "who has them, the candidate sets, the outputs (checked), the memory estimate against what is allowed, a rough time"
            ),
        ),
    ),
    "plan_json": (("--json",), dict(action="store_true", help="with --plan: print the plan as JSON")),
    "log_file": (
        ("--log-file",),
        dict(
            metavar="PATH",
            help=(
                "also append every message, progress line and (on an internal error) traceback to PATH, with times and levels "
                "(a farm's log)"
            ),
        ),
    ),
}


def run_flags(args: argparse.Namespace) -> RunFlags:
    """The ``RunFlags`` of a parsed command line (a flag the subcommand does not take keeps its default)."""
    return RunFlags(**{name: getattr(args, name) for _, name, _, _ in specs(RunFlags) if hasattr(args, name)})


_QUIET: Flag = (("--quiet",), dict(action="store_true", help="print nothing but errors (nothing from USD, numpy or Dask either)"))
_VERBOSE: Flag = (("--verbose",), dict(action="store_true", help="print every step and sub-step and, on an internal error, the traceback"))


def add_flags(parser: argparse.ArgumentParser, *names: str) -> None:
    """Add the JOB_FLAGS ``names`` to a subcommand ("quiet_verbose": --quiet | --verbose, and --log-file)."""
    for name in names:
        if name == "quiet_verbose":
            g = parser.add_mutually_exclusive_group()
            for flags, kw in (_QUIET, _VERBOSE):
                g.add_argument(*flags, **kw)
            name = "log_file"
        flags, kw = JOB_FLAGS[name]
        parser.add_argument(*flags, **kw)
