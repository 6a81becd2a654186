"""``convert``: every recipe prim of a stage, one job each (``recipe_job``), a broken one reported
while the others still convert; and the command's own --report, checked before any recipe runs."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field

from ..errors import BlendsynthError, UsageError
from ..log import Progress, ProgressLine, no_progress
from ..options import RunFlags
from ..outputs import (
    NO_RECIPE_OUTPUT,
    OutputSet,
    command_files,
    in_texture_folder_text,
    outputs_in_texture_folders,
    shared_texture_folder,
    texture_folder,
)
from ..stage.load import Inputs
from ..stage.recipe import Recipe, UsdPrim, UsdStage, recipe_inputs
from .plan import SynthRequest
from .plan_summary import PlanSummary, plan_inputs
from .report import JobReport, write_json
from .run import run_job


@dataclass
class ConvertResult:
    """What ``convert_recipes`` did: a report per converted recipe (a plan per recipe with ``plan``),
    a line per failed one."""

    reports: list[JobReport] = field(default_factory=list)
    plans: list[PlanSummary] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)


def convert_recipes(
    path: str,
    *,
    output: str | None = None,
    overlay: str | None = None,
    run: RunFlags = RunFlags(),
    bake: str | None = None,
    preview: str | None = None,
    report: str | None = None,
    output_root: str | None = None,
    allow_any_output: bool = False,
    progress: Progress = no_progress,
    plan: bool = False,
) -> ConvertResult:
    """Convert every BlendsynthRecipeAPI prim on the stage at ``path``.

    Training characters are prims of that stage, so references, payloads,
    variant selections and relative asset paths resolve as the stage composes
    them. A broken recipe is reported and the others still convert. With
    several recipes, ``bake``/``preview`` folders get one subfolder per recipe
    (named after its output). With ``plan``, each recipe gets its plan instead of a report
    (``plan_inputs``, in ``plans``): read and checked as the conversion would, nothing written.
    """
    from ..stage.files import open_stage
    from ..stage.recipe import confined_output, declared_output, find_recipes

    stage = open_stage(path)
    prims = find_recipes(stage)
    if not prims:
        raise BlendsynthError(f"{path}: no prim has the BlendsynthRecipeAPI applied; nothing to convert")
    if (output or overlay) and len(prims) > 1:
        raise UsageError(
            f"{path}: --output/--overlay name one file but the stage has {len(prims)} recipes; "
            "author blendsynth:recipe:output on each recipe instead"
        )
    outputs = [o for o in (declared_output(p) for p in prims) if o] + ([output] if output else [])
    report_out = command_report(report if not plan else None, [path], outputs)
    result = ConvertResult()
    shared = _shared_outputs(prims)
    for n, prim in enumerate(prims, 1):
        where = f"{path}:{prim.GetPath()}"
        named = _named_progress(progress, f"recipe {n} of {len(prims)} ({prim.GetPath()})") if len(prims) > 1 else progress
        try:
            if str(prim.GetPath()) in shared:
                raise BlendsynthError(shared[str(prim.GetPath())])
            req, inputs = recipe_job(stage, prim, path, output or confined_output(prim, where, output_root, allow_any_output), run, overlay)
            req.bake, req.preview = _per_recipe_folder(bake, req.output, len(prims)), _per_recipe_folder(preview, req.output, len(prims))
            with command_files({report: "--report"} if report and not plan else {}):  # no recipe reads or writes it
                if plan:  # the plan, and what the run would refuse it with
                    result.plans.append(plan_inputs(inputs, req))
                    result.failures += [recipe_failure(path, where, r) for r in result.plans[-1].refusals]
                else:
                    result.reports.append(run_job(inputs, req, named))
        except BlendsynthError as e:
            result.failures.append(recipe_failure(path, where, e))
    if report and not plan:
        with report_out:
            write_json(report_out.temp_for(report), {"reports": [r.to_json() for r in result.reports], "failures": result.failures})
            report_out.commit()
    return result


def _named_progress(progress: Progress, label: str) -> Progress:
    """``progress`` for one recipe among several: each line says which (``label``) first."""
    if isinstance(progress, ProgressLine):
        return progress.with_prefix(label)
    return lambda stage, fraction: progress(f"{label}: {stage}", fraction)


def command_report(report: str | None, stage_paths: Sequence[str], outputs: Sequence[str]) -> OutputSet:
    """The OutputSet of a command's own --report (convert's, batch's), checked before any recipe runs:
    never a file the recipe stages name (their layers, textures, masks), never a recipe's output,
    nor inside a recipe's textures folder."""
    from ..stage.write import stage_files

    protected = {o: "a recipe's output" for o in outputs}
    for path in stage_paths:
        protected.update(stage_files(path))
        protected[os.path.realpath(path)] = "an input stage (a recipe stage)"
    out = OutputSet(protected=protected)
    for o in outputs:
        out.keep_out(texture_folder(o), f"the textures folder of {o}")
    if report:
        out.add_file(report, "--report")
    return out


def _shared_outputs(prims) -> dict[str, str]:
    """{recipe prim: reason} for recipes whose output another recipe of the stage also writes."""
    from ..stage.recipe import declared_output, shared_outputs

    out = {}
    items = [(str(p.GetPath()), declared_output(p)) for p in prims]
    for real, group in shared_outputs(items, shared_texture_folder).items():
        for n in group:
            out[n] = (
                f"{real}: the textures folder of {len(group)} recipes' outputs ({', '.join(group)}); "
                "give each output its own name (out/A.usdc and out/A.usda share out/A_textures)"
            )
    for real, group in shared_outputs(items).items():
        for n in group:
            out[n] = f"blendsynth:recipe:output {real} is written by {len(group)} recipes ({', '.join(group)}); give each its own"
    for n, output, owner, folder in outputs_in_texture_folders(items):
        out.setdefault(n, in_texture_folder_text(n, output, owner, folder))
    return out


def _per_recipe_folder(folder: str | None, output: str, n_recipes: int) -> str | None:
    if folder is None or n_recipes == 1:
        return folder
    return os.path.join(folder, os.path.splitext(os.path.basename(output))[0])  # made when the recipe's outputs commit


def recipe_job(
    stage: UsdStage, prim: UsdPrim, path: str, output: str | None, run: RunFlags = RunFlags(), overlay: str | None = None
) -> tuple[SynthRequest, Inputs]:
    """The job of one recipe prim of ``stage`` (opened from ``path``) writing ``output``: its request and inputs."""
    recipe, inputs = recipe_inputs(stage, prim, path, run.time)
    if not output:
        raise BlendsynthError(f"{NO_RECIPE_OUTPUT}; author one or pass --output")
    return recipe_request(recipe, inputs, output, run, overlay), inputs


def recipe_failure(path: str, where: str, error: BlendsynthError | str) -> str:
    """The one line of a recipe that failed: the error's, led by the recipe (``file:/prim``) unless it names the file."""
    text = str(error)
    return text if text.startswith(path) else f"{where}: {text}"


def recipe_request(recipe: Recipe, inputs: Inputs, output: str, run: RunFlags = RunFlags(), overlay: str | None = None) -> SynthRequest:
    """The request of ``recipe`` (read with ``inputs``) writing ``output``."""
    return SynthRequest(
        target=inputs.target.ref.text,
        training=inputs.training_texts,
        output=output,
        options=recipe.options,
        job=recipe.job,
        run=run,
        overlay=overlay,
    )
