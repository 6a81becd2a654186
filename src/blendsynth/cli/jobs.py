"""``synth`` and ``watch``: one job from a sculpt and training characters, once or after every save."""

from __future__ import annotations

import argparse
import json
import sys

from .. import log
from ..log import LOGGER
from .flags import options_from_args, run_flags


def synth(args: argparse.Namespace) -> int:
    from ..job import SynthRequest, synth_stages

    options, job = options_from_args(args)
    req = SynthRequest(
        target=args.target,
        training=args.training,
        output=args.output,
        options=options,
        job=job,
        run=run_flags(args),
        name=args.name,
        overlay=args.overlay,
        save_recipe=args.save_recipe,
        bake=args.bake,
        bake_resolution=args.resolution,
        preview=args.preview,
        report=args.report,
    )
    if args.plan:
        from ..job import format_plan, plan_stages

        plan = plan_stages(req)
        sys.stdout.write(json.dumps(plan.to_json(), indent=2) + "\n" if args.json else format_plan(plan) + "  nothing written (--plan)\n")
        for r in plan.refusals:  # what the run would refuse with, as its error (exit 1, as the run would)
            LOGGER.error(r)
        return 1 if plan.refusals else 0
    report = synth_stages(req, args.progress)  # writes --report with the rest, all or nothing
    args.progress.end_line()
    s = report.solver
    LOGGER.info(
        f"wrote {args.output}: {len(report.characters)} characters, {report.points} points, "
        f"{report.written.blend_shapes} blend shapes ({report.written.inbetweens} inbetweens); "
        f"BP {s.bp_iterations} iteration{'s' * (s.bp_iterations != 1)} ({s.bp_stop_reason}); {report.timings['total']:.2f} s"
    )
    return 0


def watch(args: argparse.Namespace) -> int:
    from ..hosts.watch import watch_and_resolve

    options, job = options_from_args(args)

    def say(line: str) -> None:
        if line.startswith("error: "):
            LOGGER.error(line.removeprefix("error: "))
        elif line.startswith("warning: "):
            LOGGER.warning(line.removeprefix("warning: "))
        elif line.startswith("internal error: "):
            LOGGER.error(line.removeprefix("internal error: "), extra={"label": "internal error"})
        else:
            LOGGER.info(line, extra={"label": ""})

    LOGGER.addFilter(_once := log.OnlyOnce())  # the same note or warning after every save: said the first time
    try:
        return watch_and_resolve(
            args.target,
            args.training,
            args.output,
            options,
            job,
            run_flags(args),
            say=say,
            name=args.name,
            overlay=args.overlay,
            debounce_ms=args.debounce,
        )
    finally:
        LOGGER.removeFilter(_once)


COMMANDS = {"synth": synth, "watch": watch}
