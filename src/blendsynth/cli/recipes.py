"""``convert`` and ``batch``: the recipes on stages, here one after the other or as tasks on Dask."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from .. import log
from ..log import LOGGER
from ..outputs import Terminated
from .flags import run_flags

if TYPE_CHECKING:  # (the batch host imports only once a batch runs)
    from ..hosts.batch import BatchRecord, BatchResult
    from ..outputs import OutputSet


def convert(args: argparse.Namespace) -> int:
    from ..job import convert_recipes, format_plan, time_text

    result = convert_recipes(
        args.stage,
        output=args.output,
        overlay=args.overlay,
        run=run_flags(args),
        bake=args.bake,
        preview=args.preview,
        report=args.report,
        output_root=args.output_root,
        allow_any_output=args.allow_any_output,
        progress=args.progress,
        plan=args.plan,
    )
    args.progress.end_line()
    if args.plan:  # each recipe's plan; the recipes that would fail, as errors (exit 1, as the run would)
        if args.json:
            sys.stdout.write(json.dumps({"recipes": [p.to_json() for p in result.plans], "failures": result.failures}, indent=2) + "\n")
        else:
            total = sum(p.time_estimate for p in result.plans)
            sys.stdout.write(
                "".join(format_plan(p) for p in result.plans)
                + f"convert: {len(result.plans)} recipe(s), {len(result.failures)} refused; about {time_text(total)} in all (rough); "
                "nothing written (--plan)\n"
            )
        for f in result.failures:
            LOGGER.error(f)
        return 1 if result.failures else 0
    for rep in result.reports:
        LOGGER.info(f"{rep.target}: wrote {rep.output}")
    for f in result.failures:
        LOGGER.error(f)
    return 1 if result.failures else 0


def batch(args: argparse.Namespace) -> int:
    if args.plan:
        return _batch_plan(args)
    report_out = _batch_report_output(args)  # checked before any task runs
    written: list[str] = []
    try:
        result = _run_batch(args, written.extend)
    except (KeyboardInterrupt, Terminated) as e:  # the results already written are complete: say which
        signum = signal.SIGTERM if isinstance(e, Terminated) else signal.SIGINT
        name = signal.Signals(signum).name
        if written:
            LOGGER.error(
                f"interrupted ({name}) after writing {len(written)} recipe result(s), each complete "
                f"({', '.join(written)}); the others were not written",
                extra={"label": ""},
            )
        else:
            LOGGER.error(f"interrupted ({name}); no recipe result written, previous outputs kept", extra={"label": ""})
        return 128 + signum
    if report_out is not None:
        from ..job import write_json

        with report_out:
            write_json(report_out.temp_for(args.report), result.to_json())
            report_out.commit()
    ok = len(result.records) - len(result.failed)
    LOGGER.info(f"{ok} of {len(result.records)} recipes converted" + (f", {len(result.failed)} failed" if result.failed else ""))
    return 1 if result.failed else 0


def _batch_plan(args: argparse.Namespace) -> int:
    """``batch --plan``: every recipe's plan, the refused ones as errors (exit 1, as the run would)."""
    from ..hosts.batch.plan import format_batch_plan, plan_batch

    plan = plan_batch(args.stages, run_flags(args), args.output_root, args.allow_any_output, workers=args.workers)
    sys.stdout.write(json.dumps(plan.to_json(), indent=2) + "\n" if args.json else format_batch_plan(plan))
    for f in plan.failures:
        LOGGER.error(f)
    return 1 if plan.failures else 0


def _batch_report_output(args: argparse.Namespace) -> OutputSet | None:
    """The OutputSet of ``--report``: never a file a recipe stage uses, nor an output or inside its textures."""
    if not args.report:
        return None
    from ..hosts.batch import collect_tasks
    from ..job import command_report

    outputs = [t.output for t in collect_tasks(args.stages, allow_any_output=True)[0]]
    return command_report(args.report, args.stages, outputs)


def _run_batch(args: argparse.Namespace, on_interrupted: Callable[[list[str]], None]) -> BatchResult:
    """The batch, a line per recipe as it finishes (with the time left)."""
    from ..hosts.batch import run_batch

    start: list[float] = []

    def started(dashboard: str | None) -> None:
        start.append(time.perf_counter())
        if dashboard:
            LOGGER.info(f"dashboard: {dashboard}")

    def finished(rec: BatchRecord, done: int, total: int) -> None:
        now = time.perf_counter()
        LOGGER.log(*batch_record_line(rec, done, total, now - (start[0] if start else now)))

    return run_batch(
        args.stages,
        workers=args.workers,
        scheduler=args.scheduler,
        retries=args.retries,
        run=run_flags(args),
        output_root=args.output_root,
        allow_any_output=args.allow_any_output,
        on_record=finished,
        on_start=started,
        on_interrupted=on_interrupted,
    )


def batch_record_line(rec: BatchRecord, done: int, total: int, elapsed: float) -> tuple[int, str]:
    """(logging level, line) for a batch record: what it wrote or why it failed, and the time the
    batch has left (the recipes so far at their mean pace) once it has run a while."""
    left = f"; {log.eta_text(elapsed / done * (total - done))}" if done < total and elapsed >= log.ETA_AFTER_SECONDS else ""
    if rec.ok:
        cached = ", training set reused" if rec.cached_training else ""
        return (
            logging.INFO,
            f"[{done}/{total}] {rec.recipe}: wrote {rec.output} ({rec.seconds or 0.0:.1f} s on {rec.worker}{cached}){left}",
        )
    return logging.ERROR, f"[{done}/{total}] {rec.reason}{left}"


COMMANDS = {"convert": convert, "batch": batch}
