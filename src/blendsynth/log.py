"""What blendsynth says: every message through Python ``logging``, progress on one line.

- Every message goes through the ``blendsynth`` logger: notes (INFO, text
  starting "note: "), warnings (WARNING), the lines saying what was written
  (INFO), errors (ERROR). Progress goes through ``blendsynth.progress`` (INFO
  for each step, DEBUG for each sub-step). A host that configures ``logging``
  gets them all; the package adds only a ``NullHandler``, so it prints nothing
  by itself.
- The command line (``command_line``) adds its own handlers: the terminal
  (stderr, "blendsynth: warning: ..." lines; progress as one line that updates
  in place when stderr is a terminal, as plain lines when it is a log), and
  ``--log-file`` (every record, with time and level). ``--quiet`` shows errors
  only and keeps whatever else is written to the process's stderr (USD's C++
  diagnostics, numpy's warnings, Dask's logs) off the terminal.

Progress callables take ``(stage, fraction)``; a stage may name its sub-step
after ": " ("compose: labelling 12/60"). ``ProgressLine`` adds the elapsed time,
the step's percentage and, once a step has run a while, the time it has left.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Protocol, TextIO

LOGGER = logging.getLogger("blendsynth")
LOGGER.addHandler(logging.NullHandler())
PROGRESS = logging.getLogger("blendsynth.progress")

Progress = Callable[[str, float], None]


def no_progress(stage: str, fraction: float) -> None:
    """The progress callable that says nothing (the default of every job)."""


PROG = "blendsynth"

#: A step's time left is shown once it has run this long and done this share (earlier guesses jump).
ETA_AFTER_SECONDS = 2.0
ETA_AFTER_FRACTION = 0.05
#: Plain progress lines (a log, not a terminal) within one step: at most one per this many seconds.
PLAIN_EVERY_SECONDS = 2.0
#: A terminal line is redrawn at most this often.
REDRAW_SECONDS = 0.1


class Said(Protocol):
    """What ``say_report`` says of a report (a job's ``JobReport``, a batch record): its notes and warnings."""

    @property
    def notes(self) -> Sequence[str]: ...

    @property
    def warnings(self) -> Sequence[str]: ...


def say_report(report: Said, where: str = "") -> None:
    """Log a job report's notes (INFO) and warnings (WARNING), prefixed with ``where`` when given."""
    lead = f"{where}: " if where else ""
    for n in report.notes:
        LOGGER.info("note: %s%s", lead, n)
    for w in report.warnings:
        LOGGER.warning("%s%s", lead, w)


def interrupted_text(signal_name: str, committed: int = 0) -> str:
    """What an interrupted command says (its outputs are written all or nothing): ``committed``
    files were renamed into place just before the signal, else nothing was written."""
    if committed:
        return f"interrupted ({signal_name}) just after writing {committed} file(s); they are complete"
    return f"interrupted ({signal_name}); nothing written, previous outputs kept"


class OnlyOnce(logging.Filter):
    """Lets each distinct note or warning through once (``watch`` solves the same job after every save)."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: set[str] = set()

    def filter(self, record: logging.LogRecord) -> bool:
        text = record.getMessage()
        if record.levelno != logging.WARNING and not text.startswith("note: "):
            return True
        if text in self.seen:
            return False
        self.seen.add(text)
        return True


def eta_text(seconds: float) -> str:
    """'about 40 s left', 'about 3 min left'."""
    if seconds < 90:
        return f"about {max(1, round(seconds))} s left"
    if seconds < 5400:
        return f"about {round(seconds / 60)} min left"
    return f"about {seconds / 3600:.1f} h left"


def time_left(elapsed: float, fraction: float) -> float | None:
    """Seconds a step has left at ``fraction`` done after ``elapsed`` (None: too early to tell)."""
    if elapsed < ETA_AFTER_SECONDS or not ETA_AFTER_FRACTION <= fraction < 1.0:
        return None
    return elapsed * (1.0 - fraction) / fraction


class ProgressLine:
    """A progress callable: records on ``blendsynth.progress``, and the terminal's one updating line.

    stream : the terminal (or None: records only); ``live`` when it is a terminal (one line
        redrawn in place), else plain lines, one per step and at most one per
        ``PLAIN_EVERY_SECONDS`` within a step (every sub-step with ``verbose``)
    prefix : what the job is, before each line (a recipe among several)
    """

    def __init__(self, stream: TextIO | None = None, *, verbose: bool = False, live: bool | None = None, prefix: str = "") -> None:
        self.stream = stream
        self.live = bool(stream is not None and (stream.isatty() if live is None else live))
        self.verbose, self.prefix = verbose, prefix
        self.start = time.perf_counter()
        self.step: str | None = None
        self.step_start, self.last_plain, self.last_draw = self.start, -1e9, -1e9
        self._logged_step: str | None = None
        self.open = False  # a drawn line not yet ended
        self._shared: ProgressLine | None = None  # the line this one's prefix shares (``with_prefix``)

    def with_prefix(self, prefix: str) -> ProgressLine:
        """The same line for one job among several (``convert``'s recipes): its name leads."""
        other = ProgressLine(self.stream, verbose=self.verbose, live=self.live, prefix=prefix)
        other.start = self.start
        other._shared = self
        return other

    def _root(self) -> ProgressLine:
        return self if self._shared is None else self._shared

    def __call__(self, stage: str, fraction: float) -> None:
        now = time.perf_counter()
        main, _, sub = stage.partition(": ")
        if main != self.step:
            self.step, self.step_start = main, now
        left = time_left(now - self.step_start, fraction)
        parts = [f"{self.prefix}: {stage}" if self.prefix else stage, f"{fraction * 100:3.0f}%"]
        if left is not None:
            parts.append(eta_text(left))
        text = f"[{now - self.start:7.2f} s] " + " · ".join(parts)
        new_step = main != self._logged_step
        if new_step or now - self.last_plain >= PLAIN_EVERY_SECONDS:
            PROGRESS.info(text)
            self._logged_step, self.last_plain = main, now
        elif sub:
            PROGRESS.debug(text)
        root = self._root()
        if root.stream is None:
            return
        if root.live:
            if new_step or fraction >= 1.0 or now - root.last_draw >= REDRAW_SECONDS:
                root.stream.write(f"\r\x1b[K{PROG}: {text}")
                root.stream.flush()
                root.open, root.last_draw = True, now

    def end_line(self) -> None:
        """End the drawn line (before another message, and when the job is over)."""
        root = self._root()
        if root.open and root.stream is not None:
            root.stream.write("\n")
            root.stream.flush()
            root.open = False

    def clear_line(self) -> None:
        """Erase the drawn line (before an error: the step that failed is named by the error,
        and its last progress, ``read ·   0%``, would read as if it were still going)."""
        root = self._root()
        if root.open and root.stream is not None:
            root.stream.write("\r\x1b[K")
            root.stream.flush()
            root.open = False


class _TerminalFormatter(logging.Formatter):
    LABELS = {logging.WARNING: "warning: ", logging.ERROR: "error: ", logging.CRITICAL: "error: "}

    def format(self, record: logging.LogRecord) -> str:
        label = getattr(record, "label", None)
        label = self.LABELS.get(record.levelno, "") if label is None else (f"{label}: " if label else "")
        message = record.getMessage()
        if record.levelno >= logging.WARNING and "\n" in message:  # one line (a library's text may have several)
            message = "; ".join(part.strip() for part in message.splitlines() if part.strip())
        text = f"{PROG}: {label}{message}"
        if record.exc_info:  # --verbose: the traceback of an internal error
            text += "\n" + self.formatException(record.exc_info)
        return text


class _TerminalHandler(logging.StreamHandler):
    """stderr: ends the progress line before a message (erases it before an error); progress
    records only where no line is drawn."""

    def __init__(self, stream: TextIO, line: ProgressLine) -> None:
        super().__init__(stream)
        self.line = line
        self.setFormatter(_TerminalFormatter())

    def emit(self, record: logging.LogRecord) -> None:
        if record.name == PROGRESS.name and self.line.live:
            return  # drawn in place by the line itself
        if record.levelno >= logging.ERROR:
            self.line.clear_line()  # the terminal shows the error alone
        else:
            self.line.end_line()
        super().emit(record)


class _FileFormatter(logging.Formatter):
    def __init__(self) -> None:
        super().__init__("%(asctime)s %(levelname)-7s %(name)s: %(message)s")

    def format(self, record: logging.LogRecord) -> str:
        label = getattr(record, "label", None)
        if label:
            record = logging.makeLogRecord({**record.__dict__, "msg": f"{label}: {record.getMessage()}", "args": ()})
        return super().format(record)


class _LogFileHandler(logging.FileHandler):
    """A FileHandler whose first write error (a full disk) is kept, not printed as a traceback per
    record: it then writes no more, and ``outputs`` refuses to commit any job's outputs (the log
    the job was asked to keep is incomplete: "cannot be written ... nothing written")."""

    error: OSError | None = None

    def emit(self, record: logging.LogRecord) -> None:
        if self.error is None:
            super().emit(record)

    def handleError(self, record: logging.LogRecord) -> None:  # called inside emit's except: the error is the one being handled
        error = sys.exc_info()[1]
        if self.error is None and isinstance(error, OSError):
            self._failed(error)
        elif not isinstance(error, OSError):
            super().handleError(record)

    def _failed(self, error: OSError) -> None:
        from .outputs import command_file_failed

        self.error = error
        command_file_failed(self.baseFilename, error)

    def close(self) -> None:
        try:
            super().close()
        except OSError as e:  # the last flush on a full disk: kept as the first error, never a traceback
            if self.error is None:
                self._failed(e)
            with contextlib.suppress(OSError):
                if self.stream is not None:
                    self.stream.close()
            self.stream = None


def open_log_file(path: str) -> logging.Handler:
    """A handler appending every record to ``path`` (its folder made when missing); a write that
    fails stops it, and no job's outputs are committed after that (``_LogFileHandler``)."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    handler = _LogFileHandler(path, mode="a", encoding="utf-8")
    handler.setFormatter(_FileFormatter())
    handler.setLevel(logging.DEBUG)
    return handler


@contextlib.contextmanager
def command_line(*, quiet: bool = False, verbose: bool = False, log_file: logging.Handler | None = None) -> Iterator[ProgressLine]:
    """The command line's messages for one command; yields its ProgressLine.

    quiet: the terminal shows errors only, and file descriptor 2 (what USD, numpy and Dask
    write there) goes to the null device while the command runs.
    """
    saved_fd = own_stream = None
    stream = sys.stderr
    if quiet:
        sys.stderr.flush()
        saved_fd = os.dup(2)
        if _fileno(sys.stderr) == 2:  # our lines keep the real stderr; what others write to 2 goes nowhere
            stream = own_stream = os.fdopen(os.dup(saved_fd), "w", buffering=1)
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
    line = ProgressLine(None if quiet else stream, verbose=verbose)
    terminal = _TerminalHandler(stream, line)
    terminal.setLevel(logging.ERROR if quiet else (logging.DEBUG if verbose else logging.INFO))
    handlers = [terminal] + ([log_file] if log_file is not None else [])
    watched = [LOGGER, logging.getLogger("py.warnings")]
    old_levels = [lg.level for lg in watched]
    for lg in watched:
        lg.setLevel(logging.DEBUG)
        for h in handlers:
            lg.addHandler(h)
    logging.captureWarnings(True)
    try:
        yield line
    finally:
        line.end_line()
        logging.captureWarnings(False)
        for lg, level in zip(watched, old_levels):
            lg.setLevel(level)
            for h in handlers:
                lg.removeHandler(h)
        if log_file is not None:
            log_file.close()
        if saved_fd is not None:
            stream.flush()
            os.dup2(saved_fd, 2)
            os.close(saved_fd)
            if own_stream is not None:
                own_stream.close()


def _fileno(stream: TextIO) -> int | None:
    """The file descriptor behind ``stream`` (None: a Python object, as a host's or pytest's capture)."""
    try:
        return stream.fileno()
    except (AttributeError, OSError, ValueError):
        return None
