"""What ``batch --plan`` prints or writes: every recipe's plan, checked as the batch would check it, and
the time the whole batch would take."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

from ...errors import BlendsynthError
from ...job import PlanSummary, format_plan, plan_inputs, recipe_failure, recipe_job, time_text
from ...options import RunFlags
from . import collect_tasks


@dataclass(kw_only=True)
class BatchPlan:
    """What ``batch --plan`` prints (``format_batch_plan``) or writes as JSON (``to_json``)."""

    recipes: list[PlanSummary]  # each recipe's plan (its ``recipe`` says which)
    failures: list[str]
    refused: int  # recipes (or unreadable stages), not failure lines: one line may refuse two recipes
    workers: int
    time_estimate: float  # seconds for the whole batch on ``workers`` of this machine's kind

    def to_json(self) -> dict[str, Any]:
        return {
            "recipes": [p.to_json() for p in self.recipes],
            "failures": self.failures,
            "refused": self.refused,
            "workers": self.workers,
            "time_estimate": self.time_estimate,
        }


def plan_batch(
    stage_paths: Sequence[str],
    run: RunFlags = RunFlags(),
    output_root: str | None = None,
    allow_any_output: bool = False,
    workers: int | None = None,
) -> BatchPlan:
    """What ``batch`` would run, checked as it would be: every recipe's plan (``plan_inputs``), the recipes it
    would refuse, and the time the whole batch would take on ``workers`` of this machine's kind."""
    from ...stage.files import open_stage

    refused: set[str] = set()
    tasks, failures = collect_tasks(stage_paths, run, output_root=output_root, allow_any_output=allow_any_output, refused=refused)
    plans: list[PlanSummary] = []
    stages = {}
    for t in tasks:
        try:
            if t.stage_path not in stages:
                stages[t.stage_path] = open_stage(t.stage_path)
            stage = stages[t.stage_path]
            req, inputs = recipe_job(stage, stage.GetPrimAtPath(t.prim_path), t.stage_path, t.output, t.run)
            plans.append(replace(plan_inputs(inputs, req), recipe=t.where))
            failures += [recipe_failure(t.stage_path, t.where, r) for r in plans[-1].refusals]
            if plans[-1].refusals:
                refused.add(t.where)
        except BlendsynthError as e:
            failures.append(recipe_failure(t.stage_path, t.where, e))
            refused.add(t.where)
    workers = workers or os.cpu_count() or 1
    total = sum(p.time_estimate for p in plans)
    return BatchPlan(
        recipes=plans, failures=failures, refused=len(refused), workers=workers, time_estimate=total / max(1, min(workers, len(plans) or 1))
    )


def format_batch_plan(plan: BatchPlan) -> str:
    """The words of ``plan_batch``."""
    text = "".join(format_plan(p) for p in plan.recipes)
    text += "".join(f"  refused: {f}\n" for f in plan.failures)
    n = len([p for p in plan.recipes if not p.refusals])
    return text + (
        f"batch: {n} recipe(s) to convert, {plan.refused} refused; about {time_text(plan.time_estimate)} "
        f"on {plan.workers} worker(s) of this machine's kind (rough); nothing written (--plan)\n"
    )
