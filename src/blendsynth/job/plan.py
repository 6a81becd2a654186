"""The job's plan, made before any work: what it reads, what it writes, what it needs.

``SynthRequest`` is one job as asked for; ``plan_job`` reads the headers it must (masks, texture
maps), lists every file the job reads (``job_input_files``) and every file and folder it will
write, checked against them (``declare_outputs``: the guard, ``outputs.OutputSet``), and counts its
memory and time (``estimates``). ``run_job`` runs that plan; ``--plan`` prints it (``plan_summary``).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from ..errors import BlendsynthError
from ..images.textures import MeshMaps, plan_maps
from ..options import JobOptions, RunFlags, SynthOptions
from ..outputs import PREVIEW_FILES, OutputSet, bake_files, not_a_stage_name, texture_folder
from ..stage.load import Inputs
from ..stage.materials import character_textures
from ..stage.write import input_layer_paths, is_our_overlay
from .estimates import MemoryEstimate, job_memory, job_time


@dataclass(kw_only=True)
class SynthRequest:
    """One synthesis job: where from, where to, how."""

    target: str
    training: Sequence[str]
    output: str
    options: SynthOptions = field(default_factory=SynthOptions)
    job: JobOptions = field(default_factory=JobOptions)  # expressions, units, region masks
    run: RunFlags = field(default_factory=RunFlags)  # frame, strict, memory allowed, threads
    name: str | None = None
    overlay: str | None = None
    save_recipe: str | None = None
    bake: str | None = None  # folder for UV maps
    bake_resolution: int = 1024
    preview: str | None = None  # folder for preview sheets
    preview_size: int = 256
    report: str | None = None  # written with the other outputs, all or nothing


@dataclass(kw_only=True)
class TexturePlan:
    """The skin textures a job composes (``textures.compose_textures``): the meshes' maps, the
    folder they go to (beside the output: ``<output>_textures``), what reading them said."""

    meshes: list[MeshMaps] = field(default_factory=list)
    folder: str | None = None
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    skipped: str | None = None  # why a job that could compose textures does not (a quick solve)
    read: Mapping[str, str] = field(default_factory=dict)  # {texture file (each UDIM tile): what it is}: inputs, composed or not


@dataclass(kw_only=True)
class JobPlan:
    """What a job will write and need, counted and checked before any work (``plan_job``): the
    one plan that ``--plan`` prints and ``run_job`` runs."""

    outputs: OutputSet  # every destination, checked (nothing written yet)
    memory: MemoryEstimate
    time_estimate: float  # seconds on the benchmark machine (``estimates.time_estimate``)
    textures: TexturePlan = field(default_factory=TexturePlan)

    @property
    def fits(self) -> bool:
        return self.memory.fits

    def check_memory(self, inputs: Inputs) -> float:
        """Refuse, before allocating, a job that would need more memory than allowed; returns the estimate."""
        return self.memory.check(inputs)


def plan_textures(inputs: Inputs, req: SynthRequest, quick: bool = False) -> TexturePlan:
    """Which maps the job composes (none with ``--textures off``); a quick solve (a preview written
    while the sculpt changes) composes none, and says so."""
    if req.job.textures == "off":  # none composed; the characters' maps are still theirs: never written over (a bake's name)
        try:
            return TexturePlan(read=_texture_files(inputs, character_textures(inputs)[0]))
        except BlendsynthError:  # (a texture problem matters only to a job that reads them)
            return TexturePlan()
    from ..images.oiio import image_header  # (OpenImageIO loads only for a job that composes textures)

    meshes, notes, warnings = character_textures(inputs)
    read = _texture_files(inputs, meshes)
    if not meshes:
        return TexturePlan(notes=notes, warnings=warnings)
    notes += plan_maps(meshes, image_header, req.job.texture_resolution)  # each map's size, capped, from the headers
    if quick:
        return TexturePlan(notes=notes, skipped="a quick solve composes no textures; the exact result has them", read=read)
    return TexturePlan(meshes=meshes, folder=texture_folder(req.output), notes=notes, warnings=warnings, read=read)


def _texture_files(inputs: Inputs, meshes: Sequence[MeshMaps]) -> dict[str, str]:
    """{texture file (each UDIM tile): what it is} of the characters' maps (``character_textures``)."""
    names = inputs.characters.names
    return {
        f: f"an input texture, {names[k]}'s {inp} map"
        for mm in meshes
        for inp, srcs in mm.maps.items()
        for k, tex in srcs
        for f in tex.tile_files().values()
    }


def plan_job(inputs: Inputs, req: SynthRequest, quick: bool = False) -> JobPlan:
    """The job's plan: its memory (the masks' and textures' headers checked) and time, and its
    outputs (checked as they will be written)."""
    textures = plan_textures(inputs, req, quick)
    memory = job_memory(inputs, req.run.max_memory, req.job, textures.meshes, req.run.threads, req.options)
    out = declare_outputs(req, inputs, textures)
    return JobPlan(outputs=out, memory=memory, time_estimate=job_time(inputs, memory), textures=textures)


def job_input_files(inputs: Inputs, req: SynthRequest, textures: TexturePlan | None = None) -> Mapping[str, str]:
    """{real path: what it is} of every file the job reads: the stages and every layer they use
    (a recipe's stage among them), the characters' texture files (each UDIM tile), the region
    mask, the locked result and its mask. No output of the job may be one (``outputs.OutputSet``)."""
    files = {p: "an input stage" for p in input_layer_paths(inputs)}
    for path, what in (textures.read if textures is not None else {}).items():
        files.setdefault(os.path.realpath(path), what)
    job = req.job
    for mask, what in ((job.region_mask, "the region mask"), (job.lock, "the locked result (--lock)"), (job.lock_mask, "the lock mask")):
        if mask:
            files.setdefault(os.path.realpath(mask), f"an input, {what}")
    return files


def declare_outputs(req: SynthRequest, inputs: Inputs, textures: TexturePlan | None = None) -> OutputSet:
    """Every file and folder the job will write, checked against every file it reads before any
    work (see ``outputs``); the textures folder is the job's own (``owned``: never a link, its
    stale maps removed with the commit)."""
    protected = dict(job_input_files(inputs, req, textures))
    if req.overlay and os.path.realpath(req.overlay) in protected and is_our_overlay(req.overlay):
        protected.pop(os.path.realpath(req.overlay))  # the sculpt's stage sublayers our own overlay to show it
    out = OutputSet(protected=protected)
    for path, flag in ((req.output, "--output"), (req.overlay, "--overlay"), (req.save_recipe, "--save-recipe")):
        if path:
            out.add_file(path, flag)
            if not_a_stage_name(path):
                raise BlendsynthError(f"{path}: the {flag} file must end in .usdc, .usda or .usd")
    if req.report:
        out.add_file(req.report, "--report")
    if textures is not None and textures.folder:
        out.add_folder(textures.folder, "textures", owned=True)
    for folder, flag, names in ((req.bake, "--bake", bake_files(inputs.mesh_paths)), (req.preview, "--preview", PREVIEW_FILES)):
        if folder:
            out.add_folder(folder, flag)
            out.expect_files(folder, names, flag)  # their names are known now: refused before any work
    return out
