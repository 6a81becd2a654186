"""The ``blendsynth`` command (its console script) and ``python -m blendsynth``.

``run`` imports the command line itself, inside its handler: a Ctrl-C while
numpy, scipy and USD are still being imported (the first second) is the one
line an interrupted command prints, never a ``KeyboardInterrupt`` traceback.
(``import blendsynth``, which runs before this module, imports none of them.)
"""

import signal
import sys
from collections.abc import Callable


def run() -> None:
    """Run the command line and exit with its code (130 when Ctrl-C came before it could say so)."""
    try:
        main = _import_main()
        code = main()
    except KeyboardInterrupt:
        from .log import interrupted_text

        sys.stderr.write(f"blendsynth: {interrupted_text('SIGINT')}\n")
        code = 128 + signal.SIGINT
    raise SystemExit(code)


def _import_main() -> Callable[[], int]:
    """``blendsynth.cli.main``, imported with Ctrl-C heard as Ctrl-C: one landing inside an extension's
    import can come out of it as another error (numpy's ImportError, "PyCapsule_Import could not
    import module") or be swallowed by a callback ("Exception ignored in ... KeyboardInterrupt")."""
    heard: list[int] = []

    def note(signum: int, frame: object) -> None:
        heard.append(signum)
        raise KeyboardInterrupt

    ours = signal.getsignal(signal.SIGINT) is signal.default_int_handler  # (not where the shell ignores it)
    if ours:
        signal.signal(signal.SIGINT, note)
    report = sys.unraisablehook
    sys.unraisablehook = lambda u: None if heard and isinstance(u.exc_value, KeyboardInterrupt) else report(u)
    try:
        from .cli import main
    except Exception:
        if heard:
            raise KeyboardInterrupt from None
        raise
    finally:
        sys.unraisablehook = report
        if ours:
            signal.signal(signal.SIGINT, signal.default_int_handler)
    if heard:  # (swallowed on its way: still an interruption)
        raise KeyboardInterrupt
    return main


if __name__ == "__main__":
    run()
