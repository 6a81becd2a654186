"""Pipeline hooks without a pipeline framework: collect -> validate -> extract -> integrate.

    from blendsynth.hosts import hooks
    results = hooks.publish("shots/sq010/recipes.usda")      # every step's record
    failed = [r for r in results if not r.success]

A thin layer over the steps of ``blendsynth.job.publish`` (the pyblish plugins of
``blendsynth.hosts.pyblish`` run the same steps). No step raises for a bad asset:
each returns a ``HookResult`` record (``success=False`` with its one-line
messages), and nothing is extracted after a failed validation, nor
integrated after a failed extraction.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from typing import Literal

from ..job import publish as steps
from ..errors import BlendsynthError
from ..job.publish import Instance

__all__ = ["HookResult", "Instance", "StepData", "collect", "extract", "integrate", "publish", "validate"]


Step = Literal["collect", "validate", "extract", "integrate"]


@dataclass(frozen=True, kw_only=True)
class StepData:
    """What a step found or made: each step fills its own field."""

    instances: tuple[str, ...] = ()  # collect: the recipes found (file:/prim)
    characters: tuple[str, ...] = ()  # validate: the recipe's training characters
    staged: str | None = None  # extract: the result in the staging folder
    output: str | None = None  # integrate: the published result


@dataclass(kw_only=True)
class HookResult:
    """One step's record for one recipe (or, for collect, the stage): ``success=False`` with its one-line messages."""

    step: Step
    instance: str
    success: bool
    messages: list[str] = field(default_factory=list)
    data: StepData = field(default_factory=StepData)


def collect(stage_path: str, output_root: str | None = None, allow_any_output: bool = False) -> tuple[list[Instance], HookResult]:
    try:
        found = steps.collect(stage_path, output_root, allow_any_output)
    except BlendsynthError as e:
        return [], HookResult(step="collect", instance=stage_path, success=False, messages=[str(e)])
    return found, HookResult(
        step="collect", instance=stage_path, success=True, messages=[], data=StepData(instances=tuple(i.name for i in found))
    )


def validate(instance: Instance) -> HookResult:
    try:
        errors = steps.validate(instance)
    except BlendsynthError as e:
        errors = [str(e)]
    return HookResult(
        step="validate", instance=instance.name, success=not errors, messages=errors, data=StepData(characters=tuple(instance.characters))
    )


def extract(instance: Instance, staging_dir: str) -> HookResult:
    try:
        staged = steps.extract(instance, staging_dir)
    except BlendsynthError as e:
        return HookResult(step="extract", instance=instance.name, success=False, messages=[str(e)])
    return HookResult(
        step="extract",
        instance=instance.name,
        success=True,
        messages=list(instance.report.warnings if instance.report else []),
        data=StepData(staged=staged),
    )


def integrate(instance: Instance) -> HookResult:
    try:
        output = steps.integrate(instance)
    except BlendsynthError as e:
        return HookResult(step="integrate", instance=instance.name, success=False, messages=[str(e)])
    return HookResult(step="integrate", instance=instance.name, success=True, messages=[], data=StepData(output=output))


def publish(
    stage_path: str, staging_dir: str | None = None, output_root: str | None = None, allow_any_output: bool = False
) -> list[HookResult]:
    """Run every step for every recipe on the stage; returns all the records."""
    instances, record = collect(stage_path, output_root, allow_any_output)
    results = [record]
    with tempfile.TemporaryDirectory() as tmp:
        for inst in instances:
            v = validate(inst)
            results.append(v)
            if not v.success:
                continue
            e = extract(inst, staging_dir or tempfile.mkdtemp(dir=tmp))
            results.append(e)
            if e.success:
                results.append(integrate(inst))
    return results
