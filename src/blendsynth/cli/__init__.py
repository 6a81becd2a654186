"""The ``blendsynth`` command line: ``main(argv) -> exit code``.

    blendsynth synth --target SCULPT.usd --training A.usd B.usd ... --output NEW.usdc [options]

Exit codes: 0 success, 1 failure (one line on stderr, nothing written),
2 bad usage. ``python -m blendsynth`` is the same program (``blendsynth.__main__``,
which imports this package inside its Ctrl-C handler).

The modules: ``parser`` (every subcommand and its arguments), ``flags`` (the flags they
share and the option table's), ``usage`` (what argparse cannot check), one module per
group of subcommands (``jobs``: synth, watch; ``recipes``: convert, batch; ``stages``:
inspect, validate, diff, bake, preview; ``install``: plugin-path, blender-extension) and
``reference`` (the README's summary and docs/cli.md, printed from the parser; run as
``python -m blendsynth.cli.reference``, so not imported here).
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Callable

from .. import log
from ..errors import BlendsynthError, UsageError
from ..log import LOGGER
from ..outputs import LAST_COMMITTED, SIGNALLED, Terminated, command_files, signals_as_exceptions
from . import install, jobs, recipes, stages
from .flags import JOB_FLAGS, add_option_flags, options_from_args, run_flags
from .parser import PROG, build_parser
from .recipes import batch_record_line
from .usage import usage_problem

__all__ = [
    "COMMANDS",
    "JOB_FLAGS",
    "PROG",
    "add_option_flags",
    "batch_record_line",
    "build_parser",
    "main",
    "options_from_args",
    "run_flags",
]

#: What runs each subcommand: {name: its function of the parsed arguments, returning the exit code}.
COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {**jobs.COMMANDS, **recipes.COMMANDS, **stages.COMMANDS, **install.COMMANDS}


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # named by the subcommand they were given to, not the top-level usage
        parser.subcommands[args.command].error(f"unrecognized arguments: {' '.join(extra)}")
    bad = usage_problem(args)
    if bad:
        parser.subcommands[args.command].error(bad)
    verbose = getattr(args, "verbose", False)
    log_file = None
    if getattr(args, "log_file", None):
        try:
            log_file = log.open_log_file(args.log_file)
        except OSError as e:
            sys.stderr.write(f"{PROG}: error: --log-file {args.log_file}: cannot append to it ({e.strerror}); name a writable file\n")
            return 1
    try:
        with log.command_line(quiet=getattr(args, "quiet", False), verbose=verbose, log_file=log_file) as line:
            args.progress = line
            return _run(args, verbose)
    except UsageError as e:  # bad usage known once a stage was opened: as argparse's (exit 2), on the real stderr
        parser.subcommands[args.command].error(str(e))


def _run(args: argparse.Namespace, verbose: bool) -> int:
    """The subcommand, its failures as one line each (through the ``blendsynth`` logger)."""
    try:
        log_file = getattr(args, "log_file", None)
        with signals_as_exceptions(), command_files({log_file: "--log-file"} if log_file else {}):
            return COMMANDS[args.command](args)
    except UsageError as e:
        LOGGER.debug(f"bad usage: {e}")  # (--log-file); main reports it once the terminal is the real one again
        raise
    except BlendsynthError as e:
        LOGGER.error(str(e))
        return 1
    except (KeyboardInterrupt, Terminated) as e:
        return _interrupted(signal.SIGTERM if isinstance(e, Terminated) else signal.SIGINT)
    except MemoryError:  # the estimate admitted it, the machine did not have it (other processes, a lower ulimit)
        LOGGER.error(
            "out of memory: this machine (or its limits) could not give the job what it needed; "
            "close other work, use fewer characters, points or expressions, or pass a lower --max-memory to be "
            "told before the work starts"
        )
        return 1
    except Exception as e:  # never a bare traceback for a user
        if SIGNALLED:  # SIGTERM landed inside a USD call and came back out as another error: interrupted
            LOGGER.debug(f"after {signal.Signals(SIGNALLED[-1]).name}", exc_info=True)
            return _interrupted(SIGNALLED[-1])
        if _interrupt_within(e):  # Ctrl-C inside a lazy import's class creation: Python wraps it in a RuntimeError
            LOGGER.debug("after SIGINT", exc_info=True)
            return _interrupted(signal.SIGINT)
        LOGGER.debug("internal error", exc_info=True)  # the traceback: in --log-file always, on the terminal with --verbose
        LOGGER.error(f"{type(e).__name__}: {e} (rerun with --verbose for details; please report it)", extra={"label": "internal error"})
        return 1


def _interrupt_within(error: BaseException) -> bool:
    """Whether a KeyboardInterrupt is among the causes of ``error`` (Python 3.11 turns one raised in a
    descriptor's ``__set_name__``, as a dataclass is made during an import, into a RuntimeError)."""
    seen: set[int] = set()
    e: BaseException | None = error
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


def _interrupted(signum: int) -> int:
    """One line saying what an interrupted job left (OutputSet kept it all or nothing); 128 + the signal."""
    # LAST_COMMITTED: it came while the last files were being renamed into place
    LOGGER.error(log.interrupted_text(signal.Signals(signum).name, len(LAST_COMMITTED)), extra={"label": ""})
    return 128 + signum
