"""Stage to stage, as the paper reads: read -> (align) -> compose -> synthesize -> author.

This is what the command line and pipeline hooks call. ``run_job`` plans the job (``plan``),
composes and synthesizes it, and writes every output; it returns the ``JobReport`` and never
leaves a partial output: the result is built in memory and written atomically at the very end,
after ``strict`` had its say. A ``Cancel`` token (``job.cancel``) stops it between steps and at its
next progress step, with nothing written.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable, Iterator, MutableMapping
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from ..compose import compose
from ..errors import BlendsynthError
from ..images.textures import MeshMaps
from ..log import Progress, no_progress, say_report
from ..model import Composition
from ..outputs import OutputSet
from ..stage.load import Inputs, load_inputs
from ..stage.recipe import write_recipe
from ..stage.write import AssetWriter, write_overlay
from ..synthesize import Synthesizer, sculpt_free_systems
from ..threads import Factorizations, thread_count
from ..version import __version__
from .cancel import Cancel
from .masks import read_lock, region_allowances
from .plan import SynthRequest, TexturePlan, plan_job
from .report import JobInputs, JobReport, Written, write_json
from .rig import synthesize_rig

T = TypeVar("T")


class StrictWarningsError(BlendsynthError):
    """--strict: warnings were raised, so nothing was written."""


@dataclass(kw_only=True)
class Solved:
    """A composition and neutral made already (by a ``Session``), and the cache of its factorizations."""

    composition: Composition
    neutral: np.ndarray  # (n, 3)
    compose_seconds: float
    synthesize_seconds: float
    cache: Factorizations
    exact: bool = True  # a cold solve (what synth composes); False: a warm one, written as a preview


def synth_stages(req: SynthRequest, progress: Progress = no_progress, cancel: Cancel | None = None) -> JobReport:
    """Run one job from stage arguments; returns the report (see README, "--report"). ``cancel``:
    see ``run_job``."""
    t = time.perf_counter()
    reading = cancel.watching(progress) if cancel is not None else progress
    reading("read", 0.0)
    inputs = load_inputs(
        req.target, req.training, time=req.run.time, convert_units=req.job.convert_units, expressions=req.job.expressions, progress=reading
    )
    return run_job(inputs, req, progress, read_seconds=time.perf_counter() - t, cancel=cancel)


def run_job(
    inputs: Inputs,
    req: SynthRequest,
    progress: Progress = no_progress,
    read_seconds: float = 0.0,
    solved: Solved | None = None,
    cancel: Cancel | None = None,
) -> JobReport:
    """Plan, compose, synthesize and write one job, from inputs already read; every output appears
    together or not at all. What ``synth``, ``convert``, ``batch``, publishing and ``Session.write``
    (so ``watch``) all run.

    solved : optional ``Solved`` (a session's composition and neutral, with the
        factorizations it keeps), used instead of composing afresh.
    cancel : optional ``Cancel`` token: once cancelled, the job raises ``Cancelled`` at its next
        step or progress call, up to the moment its outputs are committed, and writes nothing.
    """
    t0 = time.perf_counter()
    check = cancel.check if cancel is not None else _not_cancelled
    progress = cancel.watching(progress) if cancel is not None else progress
    check()
    plan = plan_job(inputs, req, quick=solved is not None and not solved.exact)
    estimate = plan.check_memory(inputs)
    outputs = plan.outputs
    with outputs:
        if req.bake:  # fail before any work when a mesh has no UVs
            _check_uvs(inputs)
        report, writer, comp = _compose_and_synthesize(inputs, req, progress, solved)
        report.timings["read"] = read_seconds
        report.memory_estimate = estimate
        report.time_estimate = plan.time_estimate
        report.warnings += plan.textures.warnings
        report.notes += plan.textures.notes + ([plan.textures.skipped] if plan.textures.skipped else [])
        _refuse_if_strict(req, report.warnings)
        check()
        progress("write", 0.0)
        t = time.perf_counter()
        _write(_Writing(inputs=inputs, req=req, report=report, writer=writer, comp=comp, outputs=outputs, progress=progress), plan.textures)
        report.timings["write"] = time.perf_counter() - t
        report.timings["total"] = time.perf_counter() - t0 + read_seconds
        if req.report:
            write_json(outputs.temp_for(req.report), report.to_json())
        check()  # the last moment a cancel leaves every destination as it was
        outputs.commit()
    say_report(report)  # to the ``blendsynth`` logger: a host's logging, the command line's terminal and --log-file
    return report


def _not_cancelled() -> None:
    """The check of a job run without a ``Cancel`` token."""


def _check_uvs(inputs: Inputs) -> None:
    """Every mesh has UVs (a bake's), else its one-line error now, before any work."""
    from ..stage.pictures import uv_layout  # (pictures and OpenImageIO load only when asked for)

    first = inputs.training[0]
    for ms in first.meshes:
        uv_layout(first.stage.GetPrimAtPath(ms.prim_path), ms.topology, first.where(ms.prim_path))


def _refuse_if_strict(req: SynthRequest, warnings: list[str]) -> None:
    if req.run.strict and warnings:
        raise StrictWarningsError(f"--strict: {len(warnings)} warning(s), nothing written; first: {warnings[0]}")


def _timed(iterable: Iterable[T], totals: MutableMapping[str, float], key: str) -> Iterator[T]:
    """Yield from ``iterable``, adding the time spent producing items to ``totals[key]``."""
    it = iter(iterable)
    while True:
        t = time.perf_counter()
        try:
            item = next(it)
        except StopIteration:
            totals[key] = totals.get(key, 0.0) + time.perf_counter() - t
            return
        totals[key] = totals.get(key, 0.0) + time.perf_counter() - t
        yield item


def _name_from_output(path: str) -> str:
    return os.path.splitext(os.path.basename(path))[0] or "Character"


def _solve(
    inputs: Inputs, req: SynthRequest, progress: Progress, solved: Solved | None, timings: dict[str, float]
) -> tuple[Composition, np.ndarray, Synthesizer, float]:
    """The composition and the neutral (``solved``'s, else made now), the synthesizer of the
    expressions, and the clock its synthesis time counts from."""
    clock = time.perf_counter()
    if solved is not None:
        synth = Synthesizer(
            inputs.characters, solved.composition, inputs.target_points, req.options, cache=solved.cache, threads=req.run.threads
        )
        timings["compose"] = solved.compose_seconds
        return solved.composition, solved.neutral, synth, clock - solved.synthesize_seconds
    allowed, locked = region_allowances(inputs, req.job), read_lock(inputs, req.job)  # (their errors first)
    cache = Factorizations()
    if thread_count(req.run.threads, inputs.characters.topology.n_points) > 1:
        for system in sculpt_free_systems(inputs.characters, req.options):  # made while composing
            cache.start(*system)
    progress("compose", 0.0)
    comp = compose(inputs.characters, inputs.target_points, req.options, progress, allowed=allowed, locked=locked, threads=req.run.threads)
    timings["compose"] = time.perf_counter() - clock
    clock = time.perf_counter()
    progress("synthesize: neutral", 0.0)
    synth = Synthesizer(inputs.characters, comp, inputs.target_points, req.options, cache=cache, threads=req.run.threads)
    return comp, synth.neutral(), synth, clock


def _compose_and_synthesize(
    inputs: Inputs, req: SynthRequest, progress: Progress, solved: Solved | None = None
) -> tuple[JobReport, AssetWriter, Composition]:
    """The paper's two halves; returns the report, the asset writer holding every shape, and the composition."""
    timings: dict[str, float] = {}
    comp, neutral, synth, clock = _solve(inputs, req, progress, solved, timings)
    rig = synthesize_rig(inputs.skins, inputs.characters.neutrals, comp.weights, neutral) if inputs.skins else None
    writer = AssetWriter(inputs, comp, neutral, req.name or _name_from_output(req.output), rig=rig)
    names = inputs.expression_names
    with_normals = {e for e, per_char in inputs.plan.items() if any(s.has_normal_offsets for m in per_char.values() for s in m.values())}
    warnings = list(inputs.warnings) + list(comp.report.warnings)
    authoring = 0.0
    for j, shape in enumerate(synth.expressions(_timed(inputs.expressions(names), timings, "read_expressions"))):
        warnings += list(shape.warnings)
        t = time.perf_counter()
        writer.add_expression(shape, normal_offsets=shape.name in with_normals)
        authoring += time.perf_counter() - t
        progress(f"synthesize: shape {j + 1} of {len(names)} ({shape.name})", (j + 1) / max(1, len(names)))
    # the loop interleaves reading, synthesis and authoring: report them apart
    timings["synthesize"] = time.perf_counter() - clock - timings.get("read_expressions", 0.0) - authoring
    timings["author_expressions"] = authoring
    report = JobReport(
        blendsynth=__version__,
        inputs=JobInputs(target=inputs.target.asset_ref(), training=[c.asset_ref() for c in inputs.training]),
        target=inputs.target.ref.text,
        characters=list(inputs.characters.names),
        meshes=inputs.mesh_paths,
        points=int(inputs.characters.topology.n_points),
        expressions=names,
        parameters=req.options.to_dict(),
        solver=comp.report,
        warnings=warnings,
        notes=list(inputs.notes) + list(comp.report.notes),
        output=req.output,
        solve="exact" if solved is None or solved.exact else "quick",
        timings=timings,
        written=Written(normal_offsets_recomputed_for=sorted(with_normals)),
        rig=rig.report(list(inputs.characters.names)) if rig is not None else None,
    )
    return report, writer, comp


@dataclass(frozen=True, kw_only=True)
class _Writing:
    """A job being written: its inputs and request, its report, the asset writer holding every
    shape, the composition, the outputs (their temporary places) and the progress callable."""

    inputs: Inputs
    req: SynthRequest
    report: JobReport
    writer: AssetWriter
    comp: Composition
    outputs: OutputSet
    progress: Progress


def _write(job: _Writing, textures: TexturePlan | None = None) -> None:
    """Every output into its temporary place (committed by the caller)."""
    req, report, outputs = job.req, job.report, job.outputs
    files = []
    if textures is not None and textures.meshes and textures.folder:  # first: the result's materials name the files
        files += _write_textures(job, textures.meshes, textures.folder)
    result = outputs.temp_for(req.output)
    summary = job.writer.save(result, dict(report.provenance(req.output)))
    files = [req.output] + files
    if req.overlay:
        write_overlay(outputs.temp_for(req.overlay), job.inputs, job.comp, dict(report.provenance(req.overlay)))
        files.append(req.overlay)
    if req.save_recipe:
        write_recipe(outputs.temp_for(req.save_recipe), job.inputs, req.output, req.options, req.job, at=req.save_recipe)
        files.append(req.save_recipe)
    files += _write_pictures(job, result, textures)
    w = report.written
    w.meshes, w.blend_shapes, w.inbetweens = summary.meshes, summary.blend_shapes, summary.inbetweens
    w.sparse_shapes, w.frames, w.files = summary.sparse_shapes, summary.frames, files


def _write_textures(job: _Writing, maps: list[MeshMaps], folder: str) -> list[str]:
    """The composed skin textures into their staging folder, named by the result's materials; returns their files."""
    from ..images.textures import compose_textures

    req = job.req
    job.progress("textures", 0.0)
    t = time.perf_counter()
    staging = job.outputs.staging_for(folder)
    written, notes, warnings = compose_textures(
        maps,
        job.comp.weights,
        job.inputs.starts,
        staging,
        req.job.texture_resolution,
        job.progress,
        thread_count(req.run.threads),  # (maps have millions of texels: the machine's CPUs unless told)
        req.job.non_finite_texels,
    )
    job.report.notes += notes
    job.report.warnings += warnings  # (maps left out for NaN or inf texels: found as they are read)
    _refuse_if_strict(req, warnings)
    job.writer.add_materials(written, os.path.basename(folder))
    job.report.timings["textures"] = time.perf_counter() - t
    return [os.path.join(folder, f) for f in sorted(os.listdir(staging))]


def _write_pictures(job: _Writing, result: str, textures: TexturePlan | None) -> list[str]:
    """The --bake maps and --preview sheets of the result written at ``result``; returns their files."""
    req, outputs = job.req, job.outputs
    if not (req.bake or req.preview):
        return []
    from ..stage.pictures import bake_stage, preview_stage

    files = []
    if req.bake:
        job.progress("bake", 0.0)
        made = bake_stage(result, outputs.staging_for(req.bake), req.bake_resolution)
        files += [os.path.join(req.bake, os.path.basename(f)) for f in made]
    if req.preview:
        job.progress("preview", 0.0)
        made, notes = preview_stage(
            result,
            outputs.staging_for(req.preview),
            req.preview_size,
            textures_at=outputs.staging_for(textures.folder) if textures is not None and textures.folder else None,
            anchor=req.output,
        )
        files += [os.path.join(req.preview, os.path.basename(f)) for f in made]
        job.report.warnings += notes
    return files
