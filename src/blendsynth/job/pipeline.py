"""Stage to stage, as the paper reads: read -> (align) -> compose -> synthesize -> author.

This is what the command line and pipeline hooks call. It returns a report
(plain data, JSON-ready) and never leaves a partial output: the result is
built in memory and written atomically at the very end, after ``strict`` had
its say.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

from ..version import __version__
from ..compose import compose
from ..errors import BlendsynthError, OutputError, UsageError
from ..options import JobOptions, RunFlags, SynthOptions
from ..stage.load import Inputs, load_inputs
from ..stage.recipe import recipe_inputs, write_recipe
from ..outputs import (
    NO_RECIPE_OUTPUT,
    PREVIEW_FILES,
    bake_files,
    OutputSet,
    command_files,
    in_texture_folder_text,
    not_a_stage_name,
    outputs_in_texture_folders,
    shared_texture_folder,
    texture_folder,
)
from ..stage.write import AssetWriter, input_layer_paths, is_our_overlay, write_overlay
from .rig import synthesize_rig
from ..synthesize import Synthesizer, sculpt_free_systems
from ..images.textures import TextureCost, texture_cost
from ..threads import Factorizations, machine_memory, thread_count
from ..log import Progress, ProgressLine, say_report


#: What a result written from a quick warm solve records (``provenance["preview"]``).
PREVIEW_NOTE = (
    "a quick warm solve, written while the sculpt was changing (its expressions blended directly); "
    "the exact result (what blendsynth synth writes) replaces it once the sculpt stops changing"
)


class StrictWarningsError(BlendsynthError):
    """--strict: warnings were raised, so nothing was written."""


@dataclass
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


def _timed(iterable, totals: dict, key: str):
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


def _vertex_uv(inputs: Inputs):
    """(N, 2) a UV per vertex of the concatenated meshes (the target's UVs, else the
    first training character's; NaN where a mesh has none)."""
    import numpy as np

    from ..errors import StageError
    from ..stage.pictures import uv_layout

    rows = []
    for i, ms in enumerate(inputs.target.meshes):
        uv = None
        for src in (inputs.target, inputs.training[0]):
            m = src.meshes[i]
            try:
                uv = uv_layout(src.stage.GetPrimAtPath(m.prim_path), m.topology, src.where(m.prim_path)).vertex_uv(m.topology.n_points)
                break
            except StageError:
                continue
        rows.append(uv if uv is not None else np.full((ms.topology.n_points, 2), np.nan))
    return np.concatenate(rows)


def _name_from_output(path: str) -> str:
    return os.path.splitext(os.path.basename(path))[0] or "Character"


def synth_stages(req: SynthRequest, progress: Progress = lambda stage, fraction: None) -> dict:
    """Run one job from stage arguments; returns the report (see README, "--report")."""
    t = time.perf_counter()
    progress("read", 0.0)
    inputs = load_inputs(
        req.target, req.training, time=req.run.time, convert_units=req.job.convert_units, expressions=req.job.expressions, progress=progress
    )
    return run_job(inputs, req, progress, read_seconds=time.perf_counter() - t)


def plan_stages(req: SynthRequest) -> dict:
    """What the job would do, read and checked as the job would (inputs, outputs, memory), writing nothing."""
    inputs = load_inputs(req.target, req.training, time=req.run.time, convert_units=req.job.convert_units, expressions=req.job.expressions)
    return plan_inputs(inputs, req)


def plan_inputs(inputs: Inputs, req: SynthRequest) -> dict:
    """``plan_stages`` from inputs already read: characters and their files, every expression and
    inbetween with the characters that have it, the outputs (checked), the memory estimate."""
    from math import comb

    from ..geometry.candidates import CANDIDATE_CHARACTERS

    names = list(inputs.characters.names)
    plan = plan_job(inputs, req)  # checked now, as the job checks them; nothing is written
    memory = plan.memory
    search: SearchSize = memory["search"]
    n_labels = comb(len(names), search.set_size)
    expressions = [_plan_expression(e, per_char, names, inputs.inbetween_weights.get(e, {})) for e, per_char in inputs.plan.items()]
    warnings = list(inputs.warnings) + [w for e in expressions for w in e["warnings"]] + plan.textures.warnings
    return {
        "target": inputs.target.where(),
        "characters": [{"name": c.name, "from": c.asset_ref()} for c in inputs.training],
        "points": int(inputs.characters.topology.n_points),
        "meshes": inputs.mesh_paths,
        "expressions": expressions,
        "candidate_sets": (
            f"{n_labels:,} set{'s' * (n_labels != 1)} of {search.set_size}, pruned to the sets of each sample's "
            f"{min(CANDIDATE_CHARACTERS, len(names))} best characters"
            if search.pruned
            else f"{n_labels:,} set{'s' * (n_labels != 1)} of {search.set_size}, all weighed"
        ),
        "outputs": plan.outputs.destinations(),
        "memory_estimate": memory["need"],
        "memory_allowed": memory["limit"],
        "time_estimate": plan.time_estimate,
        "fits": plan.fits,
        "textures": [
            {
                "mesh": mm.rel_path,
                "map": name,
                "characters": [names[k] for k, _ in srcs],
                "folder": plan.textures.folder,
                "sizes": {str(tile): list(wh) for tile, wh in mm.sizes.get(name, {}).items()},  # (capped: textures.composed_size)
            }
            for mm in plan.textures.meshes
            for name, srcs in mm.maps.items()
        ],
        "warnings": warnings,
        "notes": list(inputs.notes) + plan.textures.notes,
        "refusals": _plan_refusals(inputs, req, plan, warnings),
    }


def _plan_refusals(inputs: Inputs, req: SynthRequest, plan: JobPlan, warnings: list[str]) -> list[str]:
    """Why the run would refuse the job, as far as the plan knows (``--plan`` exits 1 for any):
    more memory than allowed (the run's own error), or ``--strict`` with warnings already known."""
    out = []
    try:
        plan.check_memory(inputs)
    except BlendsynthError as e:
        out.append(str(e))
    if req.run.strict and warnings:
        out.append(f"--strict: {len(warnings)} warning(s) known before the run, so it would write nothing; first: {warnings[0]}")
    return out


def _plan_expression(name: str, per_char: dict, names: list[str], weights: dict[str, float]) -> dict:
    """One expression of the plan: the characters that have it and each of its inbetweens (in
    weight order), and the warnings the run will give for those some characters lack."""
    from ..synthesize import missing_warning

    have = [c for c in names if c in per_char]
    inbetweens = sorted(weights, key=weights.get)
    ib_have = {ib: [c for c in have if any(ib in src.inbetweens for src in per_char[c].values())] for ib in inbetweens}
    warnings = [
        missing_warning(shape, names, [c for c in names if c not in who])
        for shape, who in [(name, have)] + [(f"{name}/{ib}", ib_have[ib]) for ib in inbetweens]
        if len(who) < len(names)
    ]
    return {"name": name, "characters": have, "inbetweens": inbetweens, "inbetween_characters": ib_have, "warnings": warnings}


def format_plan(plan: dict) -> str:
    """The words of a plan."""
    lines = [f"plan for {plan['target']}: {plan['points']:,} points in {len(plan['meshes'])} mesh(es)"]
    for c in plan["characters"]:
        lines.append(f"  character {c['name']}: {c['from']}")
    for e in plan["expressions"]:
        everyone = len(plan["characters"])
        who = "all" if len(e["characters"]) == everyone else ", ".join(e["characters"])
        ibs = [
            ib if len(e["inbetween_characters"][ib]) == everyone else f"{ib} (from {', '.join(e['inbetween_characters'][ib]) or 'none'})"
            for ib in e["inbetweens"]
        ]
        ib = f"; inbetweens {', '.join(ibs)}" if ibs else ""
        lines.append(f"  expression {e['name']} (from {who}){ib}")
    lines.append(f"  candidate sets: {plan['candidate_sets']}")
    for t in plan.get("textures", []):
        who = "all" if len(t["characters"]) == len(plan["characters"]) else ", ".join(t["characters"])
        sizes = sorted({f"{w}x{h}" for w, h in t.get("sizes", {}).values()})
        lines.append(f"  texture {t['mesh']} {t['map']} (from {who}){' at ' + ', '.join(sizes) if sizes else ''} into {t['folder']}")
    for o in plan["outputs"]:
        lines.append(f"  writes {o}")
    fits = "fits" if plan["fits"] else "does NOT fit: it would be refused"
    lines.append(f"  memory: about {size_text(plan['memory_estimate'])} of the {size_text(plan['memory_allowed'])} allowed ({fits})")
    lines.append(f"  time: about {time_text(plan['time_estimate'])} (rough: from the benchmarks, on a 2-core machine)")
    lines += [f"  warning: {w}" for w in plan["warnings"]] + [f"  note: {n}" for n in plan["notes"]]
    return "\n".join(lines) + "\n"


#: Peak memory of a job ~ MEMORY_BASE + MEMORY_PER_POINT_CHARACTER * points * characters
#: + 2 factorizations of FACTOR_BYTES * n log2 n each (SuperLU's fill on mesh Laplacians:
#: nnz(L+U) measured 3.1-3.7 n log2 n on 25k-400k-point grids, ~12 bytes each, x2 for its
#: work space); fitted to bench/core.py's peak RSS (W1: 25k points x 10 characters,
#: 308 MB; W2: 97k x 20, 821 MB). 10^7 points: ~43 GB, which is why such a job died inside SuperLU.
MEMORY_BASE = 204e6
MEMORY_PER_POINT_CHARACTER = 184.0
FACTOR_BYTES = 80.0
#: ... + SHAPE_BYTES per moving point of every shape and inbetween written: the result stage is
#: built in memory before it is saved (bench/scaling.py, 2026-12-20: 500 dense shapes at 12k
#: points added 0.11 GB, 18 bytes a point-shape). Checked over that benchmark's grid (K 10-200,
#: 10k-200k points, 50-500 shapes sparse and dense, masks, the studio job): within 0.75-1.12x.
SHAPE_BYTES = 18.0
#: Without --max-memory a job may plan to use this share of the machine's memory.
MEMORY_FRACTION = 0.75


#: ... + for the exhaustive search (every sample weighs every set): EXHAUSTIVE_SAMPLE_LABEL_BYTES per
#: sample and set (its unary costs, the sequential schedule's messages, about 6 per sample, its
#: beliefs and their temporaries; bench/scaling.py's search rows, 2026-12-23: K = 40 and 60 at
#: n_k = 3, 9,880 and 34,220 sets, added 0.89 and 3.07 GB over 2,000 samples, 45 bytes each),
#: + HAMMING_TABLE_BYTES per pair of sets up to bp._HAMMING_TABLE_LABELS (the (L, L) int8 table,
#: its float32 product and the float64 then float32 rows of the decode and polish), and the
#: samples' (S, K, K) Gram matrices, GRAM_BYTES per entry (float64, the sum of the terms' and
#: its parts: --set-size 1 at K = 120 added 0.63 GB for 2,000 x 120^2 entries, 22 bytes each).
#: The pruned search forms none of these (its lists and pool are in the per-point-character term).
EXHAUSTIVE_SAMPLE_LABEL_BYTES = 45.0
HAMMING_TABLE_BYTES = 13.0
GRAM_BYTES = 24.0


@dataclass(frozen=True)
class SearchSize:
    """What the label search weighs, known before any work (``search_size``): ``labels`` candidate
    sets per sample (C(K, n_k) exhaustive, C(T, n_k) of each sample's T best characters pruned),
    each fitted over the 2^n_k - 1 faces of its simplex."""

    samples: int
    characters: int
    set_size: int
    labels: int
    pruned: bool

    @property
    def faces(self) -> int:
        return 2**self.set_size - 1


def search_size(n_points: int, options: SynthOptions, n_characters: int) -> SearchSize:
    """The label search ``options`` ask for on ``n_characters`` characters (see ``candidates.use_pruned``)."""
    from math import comb

    from ..geometry.candidates import CANDIDATE_CHARACTERS, use_pruned

    size = min(options.set_size, n_characters)
    labels = comb(n_characters, size)
    pruned = use_pruned(options.label_search, labels)
    if pruned:
        labels = comb(min(CANDIDATE_CHARACTERS, n_characters), size)
    return SearchSize(min(options.samples, n_points), n_characters, size, labels, pruned)


def memory_estimate(n_points: int, n_characters: int, shapes: int = 0, support: float = 1.0, search: SearchSize | None = None) -> float:
    """Bytes a job of this size needs at its peak (see MEMORY_BASE and EXHAUSTIVE_SAMPLE_LABEL_BYTES).

    shapes : expressions and inbetweens written; support : the share of the points they move;
    search : the label search (default: the exhaustive search of the default options)
    """
    import math

    from ..geometry.bp import _HAMMING_TABLE_LABELS

    search = search or search_size(n_points, SynthOptions(), n_characters)
    searching = 0.0
    if not search.pruned:
        searching = (
            EXHAUSTIVE_SAMPLE_LABEL_BYTES * search.samples * search.labels
            + (HAMMING_TABLE_BYTES * search.labels**2 if search.labels <= _HAMMING_TABLE_LABELS else 0.0)
            + GRAM_BYTES * search.samples * search.characters**2
        )
    return (
        MEMORY_BASE
        + MEMORY_PER_POINT_CHARACTER * n_points * n_characters
        + 2 * FACTOR_BYTES * n_points * math.log2(max(n_points, 2))
        + SHAPE_BYTES * shapes * n_points * support
        + searching
    )


#: Wall seconds of a job ~ TIME_BASE (the process starting, USD and numpy loading) + TIME_PER_POINT * n
#: + TIME_PER_POINT_CHARACTER * n * K (reading, the forms, the fits) + TIME_PER_SAMPLE_LABEL per
#: sample and candidate set weighed + TIME_PRUNED_PER_SAMPLE per sample for the pruned search's
#: own lists, and its shared pool's ``compose.labelling.cost.pool_cost`` + TIME_PER_SHAPE_POINT
#: per point of every shape (its integration over the mesh)
#: + TIME_PER_SHAPE_POINT_CHARACTER per moving point of every shape, for every character (reading
#: and blending it) + TIME_PER_MASK_BYTE of mask pixels decoded (as stored: side^2 x channels x
#: bytes a channel; an EXR's float channels cost their bytes, not only their count). Fitted to bench/scaling.py (its
#: est/wall column; the machine and the fit's spread are in decision 018). A rough figure; a
#: machine of another speed scales it.
TIME_BASE = 0.75
TIME_PER_POINT = 1.9e-5
TIME_PER_POINT_CHARACTER = 8e-7
TIME_PER_SAMPLE_LABEL = 6.5e-7
TIME_PRUNED_PER_SAMPLE = 2.7e-4
TIME_PER_SHAPE_POINT = 2.5e-7
TIME_PER_SHAPE_POINT_CHARACTER = 5.5e-8
TIME_PER_MASK_BYTE = 8e-9
#: ... a set's fit is compiled for n_k <= 3 (TIME_PER_SAMPLE_LABEL, which also prices the exhaustive
#: search's messages: fitted on its rows at K = 20-60, 1,140-34,220 sets); larger sets (or no
#: compiled kernel) take the numpy path, TIME_PER_SAMPLE_LABEL_FACE for each of the 2^n_k - 1 faces
#: of the simplex it tries (bench/scaling.py's set-size rows, n_k = 4 and 5 at K = 10).
TIME_PER_SAMPLE_LABEL_FACE = 6.5e-7
#: ... the exhaustive search forms every sample's (K, K) Gram matrix from every site's:
#: TIME_GRAM_POINT_PAIR per point and pair of characters (--set-size 1 at K = 120: most of the job).
#: The figures behind these and the masks' rows are in decision 018 (issue 37).
TIME_GRAM_POINT_PAIR = 8.5e-8
#: ... + TIME_PER_TEXEL_READ per texel of every character's texture file as stored (decoding it,
#: and resampling it where it is composed at another size) + TIME_PER_TEXEL_CHARACTER per texel of
#: every composed map, for every character that has it (the pyramids, writing), the two fitted
#: together where the sizes agree (bench/skin.py), split by bench/scaling.py's row of 4096^2
#: maps composed at 1024 + TIME_PER_MAP for each map file written (its weights rasterized, its
#: writer and readers opened, beyond its texels) + TIME_PER_TEXEL_RESAMPLED per texel composed
#: from a file of another size (bilinear resampling in numpy). The figures are in decision 018.
TIME_PER_TEXEL_READ = 2e-8
TIME_PER_TEXEL_CHARACTER = 3e-8
TIME_PER_MAP = 0.25
TIME_PER_TEXEL_RESAMPLED = 8e-8


def time_estimate(
    n_points: int,
    n_characters: int,
    shapes: int = 0,
    support: float = 1.0,
    search: SearchSize | None = None,
    mask_bytes: float = 0.0,
    textures: TextureCost = TextureCost(),
) -> float:
    """Seconds a job of this size takes on this project's benchmark machine (see TIME_BASE).

    search : the label search (``search_size``; default: the default options' exhaustive search);
    mask_bytes : of the masks' pixels as stored (``masks_cost``); textures : what composing the
    skin textures reads and blends (``textures.texture_cost``)
    """
    from ..compose.labelling.cost import pool_cost
    from ..geometry import kernels

    search = search or search_size(n_points, SynthOptions(), n_characters)
    compiled = search.set_size <= 3 and kernels.get("_simplex_kernel") is not None
    per_label = TIME_PER_SAMPLE_LABEL if compiled else TIME_PER_SAMPLE_LABEL_FACE * search.faces
    return (
        TIME_BASE
        + TIME_PER_POINT * n_points
        + TIME_PER_POINT_CHARACTER * n_points * n_characters
        + per_label * search.samples * search.labels
        + (
            TIME_PRUNED_PER_SAMPLE * search.samples + pool_cost(n_characters, search.samples, search.set_size, n_points).seconds
            if search.pruned
            else TIME_GRAM_POINT_PAIR * n_points * n_characters**2
        )
        + TIME_PER_SHAPE_POINT * n_points * shapes
        + TIME_PER_SHAPE_POINT_CHARACTER * n_points * n_characters * shapes * support
        + TIME_PER_MASK_BYTE * mask_bytes
        + TIME_PER_TEXEL_READ * textures.read
        + TIME_PER_TEXEL_CHARACTER * textures.blend
        + TIME_PER_MAP * textures.maps
        + TIME_PER_TEXEL_RESAMPLED * textures.resampled
    )


def job_time(inputs: Inputs, memory: dict) -> float:
    """``time_estimate`` of this job, from what is known before any work (``memory``: ``job_memory``'s
    count of its search, shapes, their support, its masks and textures, read once for both estimates)."""
    n, k = inputs.characters.topology.n_points, inputs.characters.n_characters
    return time_estimate(n, k, memory["shapes"], memory["support"], memory["search"], memory["mask_pixels"], memory["texture_cost"])


def time_text(seconds: float) -> str:
    """'12 s', '3.5 min', '1.2 h'."""
    if seconds < 90:
        return f"{max(1, round(seconds))} s"
    return f"{seconds / 60:.1f} min" if seconds < 5400 else f"{seconds / 3600:.1f} h"


def masks_cost(job: JobOptions) -> tuple[float, float]:
    """(bytes the job's mask images take while read, bytes of their pixels as stored: what decoding
    them costs), from their headers, which are checked here: a mask too large, unreadable or not a
    file is refused before any work."""
    masks = [(p, what) for p, what in ((job.region_mask, "region mask"), (job.lock_mask, "lock mask")) if p]
    if not masks:
        return 0.0, 0.0
    from ..images.maps import mask_bytes, mask_header  # (OpenImageIO loads only for a mask)

    headers = [mask_header(p, what) for p, what in masks]
    return float(sum(mask_bytes(*h) for h in headers)), float(sum(side * side * c * b for side, c, b in headers))


def size_text(nbytes: float) -> str:
    """'1.2 GB', '350 MB', '12 kB' (decimal units, as --max-memory takes them)."""
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if nbytes >= scale:
            return f"{nbytes / scale:.3g} {unit}"
    return f"{nbytes:.0f} bytes"


def job_memory(
    inputs: Inputs,
    limit: float | None,
    job: JobOptions = JobOptions(),
    textures: TexturePlan | None = None,
    threads: int | None = None,
    options: SynthOptions = SynthOptions(),
) -> dict:
    """What the job needs (its estimate, its label search, shapes, masks and textures) and may use
    (``limit``, else MEMORY_FRACTION of this machine's memory), counted before any work."""
    masks, mask_pixels = masks_cost(job)
    cost = TextureCost()
    if textures is not None and textures.meshes:
        from ..images.oiio import image_header

        cost = texture_cost(textures.meshes, image_header, inputs.characters.n_characters, job.texture_resolution, thread_count(threads))
    shapes, support = inputs.shape_sizes()
    n, k = inputs.characters.topology.n_points, inputs.characters.n_characters
    search = search_size(n, options, k)
    need = memory_estimate(n, k, shapes, support, search) + masks + cost.peak
    return dict(
        need=need,
        search=search,
        shapes=shapes,
        support=support,
        masks=masks,
        mask_pixels=mask_pixels,
        textures=cost.peak,
        texture_cost=cost,
        limit=MEMORY_FRACTION * machine_memory() if limit is None else limit,
    )


@dataclass
class JobPlan:
    """What a job will write and need, counted and checked before any work (``plan_job``): the
    one plan that ``--plan`` prints and ``run_job`` runs."""

    outputs: OutputSet  # every destination, checked (nothing written yet)
    memory: dict  # ``job_memory``'s: need, shapes, support, masks, limit (and textures)
    time_estimate: float  # seconds on the benchmark machine (``time_estimate``)
    textures: TexturePlan = field(default_factory=lambda: TexturePlan())

    @property
    def fits(self) -> bool:
        return self.memory["need"] <= self.memory["limit"]

    def check_memory(self, inputs: Inputs) -> float:
        """Refuse, before allocating, a job that would need more memory than allowed; returns the estimate."""
        n, k = inputs.characters.topology.n_points, inputs.characters.n_characters
        need, shapes, masks, limit = (self.memory[key] for key in ("need", "shapes", "masks", "limit"))
        if need > limit:
            with_masks = f", {size_text(masks)} of masks" if masks else ""
            raise BlendsynthError(
                f"{inputs.target.where()}: this job needs about {size_text(need)} ({n:,} points x {k} characters, "
                f"{shapes:,} shapes{with_masks}), more than the {size_text(limit)} allowed; use fewer characters, points or "
                "expressions (--expressions), smaller masks, or raise --max-memory"
            )
        return need


@dataclass
class TexturePlan:
    """The skin textures a job composes (``textures.compose_textures``): the meshes' maps, the
    folder they go to (beside the output: ``<output>_textures``), what reading them said."""

    meshes: list = field(default_factory=list)  # [textures.MeshMaps]
    folder: str | None = None
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    skipped: str | None = None  # why a job that could compose textures does not (a quick solve)
    read: dict[str, str] = field(default_factory=dict)  # {texture file (each UDIM tile): what it is}: inputs, composed or not


def plan_textures(inputs: Inputs, req: SynthRequest, quick: bool = False) -> TexturePlan:
    """Which maps the job composes (none with ``--textures off``); a quick solve (a preview written
    while the sculpt changes) composes none, and says so."""
    from ..stage.materials import character_textures

    if req.job.textures == "off":  # none composed; the characters' maps are still theirs: never written over (a bake's name)
        try:
            return TexturePlan(read=_texture_files(inputs, character_textures(inputs)[0]))
        except BlendsynthError:  # (a texture problem matters only to a job that reads them)
            return TexturePlan()
    from ..images.oiio import image_header
    from ..images.textures import plan_maps

    meshes, notes, warnings = character_textures(inputs)
    read = _texture_files(inputs, meshes)
    if not meshes:
        return TexturePlan(notes=notes, warnings=warnings)
    notes += plan_maps(meshes, image_header, req.job.texture_resolution)  # each map's size, capped, from the headers
    if quick:
        return TexturePlan(notes=notes, skipped="a quick solve composes no textures; the exact result has them", read=read)
    return TexturePlan(meshes, texture_folder(req.output), notes, warnings, read=read)


def _texture_files(inputs: Inputs, meshes) -> dict[str, str]:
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
    memory = job_memory(inputs, req.run.max_memory, req.job, textures, req.run.threads, req.options)
    out = declare_outputs(req, inputs, textures)
    return JobPlan(out, memory, job_time(inputs, memory), textures)


def job_input_files(inputs: Inputs, req: SynthRequest, textures: TexturePlan | None = None) -> dict[str, str]:
    """{real path: what it is} of every file the job reads: the stages and every layer they use
    (a recipe's stage among them), the characters' texture files (each UDIM tile), the region
    mask, the locked result and its mask. No output of the job may be one (``outputs.OutputSet``)."""
    files = {p: "an input stage" for p in input_layer_paths(inputs)}
    for path, what in (textures.read if textures is not None else {}).items():
        files.setdefault(os.path.realpath(path), what)
    job = req.job
    for path, what in ((job.region_mask, "the region mask"), (job.lock, "the locked result (--lock)"), (job.lock_mask, "the lock mask")):
        if path:
            files.setdefault(os.path.realpath(path), f"an input, {what}")
    return files


def declare_outputs(req: SynthRequest, inputs: Inputs, textures: TexturePlan | None = None) -> OutputSet:
    """Every file and folder the job will write, checked against every file it reads before any
    work (see ``outputs``); the textures folder is the job's own (``owned``: never a link, its
    stale maps removed with the commit)."""
    protected = job_input_files(inputs, req, textures)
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


def run_job(
    inputs: Inputs, req: SynthRequest, progress: Progress = lambda stage, fraction: None, read_seconds: float = 0.0, solved=None
) -> JobReport:
    """Plan, compose, synthesize and write one job, from inputs already read; every output appears
    together or not at all. What ``synth``, ``convert``, ``batch``, publishing and ``Session.write``
    (so ``watch``) all run.

    solved : optional ``Solved`` (a session's composition and neutral, with the
        factorizations it keeps), used instead of composing afresh.
    """
    t0 = time.perf_counter()
    plan = plan_job(inputs, req, quick=solved is not None and not solved.exact)
    estimate = plan.check_memory(inputs)
    outputs = plan.outputs
    with outputs:
        if req.bake:  # fail before any work when a mesh has no UVs
            from ..stage.pictures import uv_layout  # (pictures and OpenImageIO load only when asked for)

            for ms in inputs.training[0].meshes:
                uv_layout(inputs.training[0].stage.GetPrimAtPath(ms.prim_path), ms.topology, inputs.training[0].where(ms.prim_path))
        report, writer, comp = _compose_and_synthesize(inputs, req, progress, solved)
        report["timings"]["read"] = read_seconds
        report["memory_estimate"] = estimate
        report["time_estimate"] = plan.time_estimate
        report["warnings"] += plan.textures.warnings
        report["notes"] += plan.textures.notes + ([plan.textures.skipped] if plan.textures.skipped else [])
        if req.run.strict and report["warnings"]:
            w = report["warnings"]
            raise StrictWarningsError(f"--strict: {len(w)} warning(s), nothing written; first: {w[0]}")
        progress("write", 0.0)
        t = time.perf_counter()
        _write(inputs, req, report, writer, comp, outputs, progress, plan.textures)
        report["timings"]["write"] = time.perf_counter() - t
        report["timings"]["total"] = time.perf_counter() - t0 + read_seconds
        if req.report:
            write_json(outputs.temp_for(req.report), report)
        outputs.commit()
    say_report(report)  # to the ``blendsynth`` logger: a host's logging, the command line's terminal and --log-file
    return report


@dataclass
class Solved:
    """A composition and neutral made already (by a ``Session``), and the cache of its factorizations."""

    composition: object
    neutral: object
    compose_seconds: float
    synthesize_seconds: float
    cache: Factorizations
    exact: bool = True  # a cold solve (what synth composes); False: a warm one, written as a preview


def region_allowances(inputs: Inputs, job: JobOptions):
    """(n, K) the region mask's allowance of every character at every vertex, or None."""
    if not job.region_mask:
        return None
    from ..images.maps import allowances_from_mask  # (OpenImageIO loads only for a mask)

    return allowances_from_mask(job.region_mask, list(inputs.characters.names), _vertex_uv(inputs), job.region_character)


def read_lock(inputs: Inputs, job: JobOptions):
    """The ``compose.Lock`` of ``--lock PREVIOUS --lock-mask IMAGE``, or None.

    The previous result's weights and labels are read back from its stage, mesh
    by mesh in this job's mesh order; the mask is sampled at this job's UVs.
    """
    if not job.lock:
        return None
    import numpy as np

    from ..compose import Lock
    from ..errors import StageError, unreadable_file
    from ..images.maps import locked_from_mask
    from ..stage.pictures import ResultView

    problem = unreadable_file(job.lock, "a USD file", "--lock")
    if problem:
        raise StageError(problem)
    view = ResultView(job.lock)
    by_rel = {m[0].rel_path: i for i, m in enumerate(view.meshes)}
    single = len(view.meshes) == 1 and len(inputs.mesh_paths) == 1
    weights, labels, chars, subsets = [], [], None, None
    for i, rel in enumerate(inputs.mesh_paths):
        at = 0 if single else by_rel.get(rel)
        if at is None:
            raise StageError(f"{job.lock}: the locked result has no Mesh {rel!r}; lock a result of this sculpt's layout")
        ms, _, mesh_chars, w, _ = view.meshes[at]
        n = inputs.mesh_slice(i).stop - inputs.mesh_slice(i).start
        if ms.topology.n_points != n:
            raise StageError(
                f"{view.src.where(ms.prim_path)}: the locked result's mesh has {ms.topology.n_points} points; this job's {rel!r} has {n}"
            )
        lab, subsets = view.labels(at)
        chars = tuple(mesh_chars)
        weights.append(w)
        labels.append(lab)
    mask = locked_from_mask(job.lock_mask, _vertex_uv(inputs))
    return Lock(mask, np.concatenate(weights), np.concatenate(labels), job.lock, chars, subsets)


def _compose_and_synthesize(inputs: Inputs, req: SynthRequest, progress: Progress, solved: Solved | None = None):
    """The paper's two halves; returns the report, the asset writer holding every shape, and the composition."""
    timings: dict[str, float] = {}
    clock = time.perf_counter()
    if solved is None:
        allowed, locked = region_allowances(inputs, req.job), read_lock(inputs, req.job)  # (their errors first)
        cache = Factorizations()
        if thread_count(req.run.threads, inputs.characters.topology.n_points) > 1:
            for system in sculpt_free_systems(inputs.characters, req.options):  # made while composing
                cache.start(*system)
        progress("compose", 0.0)
        comp = compose(
            inputs.characters, inputs.target_points, req.options, progress, allowed=allowed, locked=locked, threads=req.run.threads
        )
        timings["compose"] = time.perf_counter() - clock
        clock = time.perf_counter()
        progress("synthesize: neutral", 0.0)
        synth = Synthesizer(inputs.characters, comp, inputs.target_points, req.options, cache=cache, threads=req.run.threads)
        neutral = synth.neutral()
    else:
        comp, neutral = solved.composition, solved.neutral
        synth = Synthesizer(inputs.characters, comp, inputs.target_points, req.options, cache=solved.cache, threads=req.run.threads)
        timings["compose"] = solved.compose_seconds
        clock -= solved.synthesize_seconds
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
        {
            "blendsynth": __version__,
            # where the geometry comes from (the same for synth and convert of its --save-recipe)
            "inputs": {"target": inputs.target.asset_ref(), "training": [c.asset_ref() for c in inputs.training]},
            "target": inputs.target.ref.text,  # as the job named it (a recipe: its prim)
            "characters": list(inputs.characters.names),
            "meshes": inputs.mesh_paths,
            "points": int(inputs.characters.topology.n_points),
            "expressions": names,
            "parameters": req.options.to_dict(),
            "solver": comp.report.to_dict(),
            "warnings": warnings,
            "notes": list(inputs.notes) + list(comp.report.notes),
            "output": req.output,
            "solve": "exact" if solved is None or solved.exact else "quick",
            "timings": timings,
            "written": {"normal_offsets_recomputed_for": sorted(with_normals)},
        }
    )
    if rig is not None:
        report["rig"] = rig.report(list(inputs.characters.names))
    return report, writer, comp


def _write(
    inputs: Inputs,
    req: SynthRequest,
    report: dict,
    writer,
    comp,
    outputs: OutputSet,
    progress: Progress,
    textures: TexturePlan | None = None,
) -> None:
    """Every output into its temporary place (committed by the caller)."""
    files = []
    if textures is not None and textures.meshes:  # first: the result's materials name the files
        from ..images.textures import compose_textures

        progress("textures", 0.0)
        t = time.perf_counter()
        written, notes, warnings = compose_textures(
            textures.meshes,
            comp.weights,
            inputs.starts,
            outputs.staging_for(textures.folder),
            req.job.texture_resolution,
            progress,
            thread_count(req.run.threads),  # (maps have millions of texels: the machine's CPUs unless told)
            req.job.non_finite_texels,
        )
        report["notes"] += notes
        report["warnings"] += warnings  # (maps left out for NaN or inf texels: found as they are read)
        if req.run.strict and warnings:
            raise StrictWarningsError(f"--strict: {len(warnings)} warning(s), nothing written; first: {warnings[0]}")
        writer.add_materials(written, os.path.basename(textures.folder))
        made = sorted(os.listdir(outputs.staging_for(textures.folder)))
        files += [os.path.join(textures.folder, f) for f in made]
        report["timings"]["textures"] = time.perf_counter() - t
    result = outputs.temp_for(req.output)
    summary = writer.save(result, report.provenance(req.output))
    files = [req.output] + files
    if req.overlay:
        write_overlay(outputs.temp_for(req.overlay), inputs, comp, report.provenance(req.overlay))
        files.append(req.overlay)
    if req.save_recipe:
        write_recipe(outputs.temp_for(req.save_recipe), inputs, req.output, req.options, req.job, at=req.save_recipe)
        files.append(req.save_recipe)
    if req.bake or req.preview:
        from ..stage.pictures import bake_stage, preview_stage
    if req.bake:
        progress("bake", 0.0)
        files += [
            os.path.join(req.bake, os.path.basename(f)) for f in bake_stage(result, outputs.staging_for(req.bake), req.bake_resolution)
        ]
    if req.preview:
        progress("preview", 0.0)
        made, notes = preview_stage(
            result,
            outputs.staging_for(req.preview),
            req.preview_size,
            textures_at=outputs.staging_for(textures.folder) if textures is not None and textures.folder else None,
            anchor=req.output,
        )
        files += [os.path.join(req.preview, os.path.basename(f)) for f in made]
        report["warnings"] += notes
    report["written"].update(
        meshes=summary.meshes,
        blend_shapes=summary.blend_shapes,
        inbetweens=summary.inbetweens,
        sparse_shapes=summary.sparse_shapes,
        frames=summary.frames,
        files=files,
    )


class JobReport(dict):
    """A job's report: what ``--report`` writes as JSON (the dict itself: inputs, parameters, the
    solver's report, warnings, notes, timings, estimates, what was written) and what the files it
    wrote record of it (``provenance``). One type, so the two cannot drift apart; a dict, so hosts,
    hooks and batch records read it as they always did."""

    #: What a file records: what made it, never when or how fast (the same job writes the same
    #: bytes; timings, the shared pool's work and host details stay in the --report JSON).
    PROVENANCE_KEYS = ("blendsynth", "inputs", "characters", "parameters", "solver", "warnings", "rig")

    def provenance(self, at: str) -> dict:
        """The provenance of the file at ``at``: its inputs relative to that file's folder, so
        previews and checks find them from any working folder, and they move with the file;
        a result of a quick warm solve says it is a preview."""
        from ..stage.read import anchored_ref

        out = {k: self[k] for k in self.PROVENANCE_KEYS if k in self}
        out["solver"] = {k: v for k, v in out["solver"].items() if k not in ("timings", "pool")}  # pool: its seconds and counts
        if self["solve"] != "exact":
            out["preview"] = PREVIEW_NOTE
        inputs = out["inputs"]
        out["inputs"] = {"target": anchored_ref(inputs["target"], at), "training": [anchored_ref(t, at) for t in inputs["training"]]}
        return out


def write_json(path: str, data: dict) -> None:
    """``data`` as JSON at ``path``, flushed to the disk (a full disk is an OutputError naming ``path``:
    an OutputSet names its destination instead)."""
    try:
        with open(path, "w") as f:
            json.dump(data, f, indent=2)
            f.flush()
            os.fsync(f.fileno())
    except OSError as e:
        raise OutputError(f"{path}: cannot be written ({e.strerror or e}); previous outputs kept") from None


@dataclass
class ConvertResult:
    """What ``convert_recipes`` did: a report per converted recipe, a line per failed one."""

    reports: list[dict] = field(default_factory=list)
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
    progress: Progress = lambda stage, fraction: None,
    plan: bool = False,
) -> ConvertResult:
    """Convert every BlendsynthRecipeAPI prim on the stage at ``path``.

    Training characters are prims of that stage, so references, payloads,
    variant selections and relative asset paths resolve as the stage composes
    them. A broken recipe is reported and the others still convert. With
    several recipes, ``bake``/``preview`` folders get one subfolder per recipe
    (named after its output). With ``plan``, each recipe's report is its plan
    (``plan_inputs``): read and checked as the conversion would, nothing written.
    """
    from ..stage.read import open_stage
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
        named = progress
        if len(prims) > 1:  # which recipe each line is about
            label = f"recipe {n} of {len(prims)} ({prim.GetPath()})"
            named = (
                progress.with_prefix(label)
                if isinstance(progress, ProgressLine)
                else (lambda stage, fraction, _label=label: progress(f"{_label}: {stage}", fraction))
            )
        try:
            if str(prim.GetPath()) in shared:
                raise BlendsynthError(shared[str(prim.GetPath())])
            req, inputs = recipe_job(stage, prim, path, output or confined_output(prim, where, output_root, allow_any_output), run, overlay)
            req.bake, req.preview = _per_recipe_folder(bake, req.output, len(prims)), _per_recipe_folder(preview, req.output, len(prims))
            with command_files({report: "--report"} if report and not plan else {}):  # no recipe reads or writes it
                if plan:  # the plan, and what the run would refuse it with
                    result.reports.append(plan_inputs(inputs, req))
                    result.failures += [_recipe_failure(path, where, r) for r in result.reports[-1]["refusals"]]
                else:
                    result.reports.append(run_job(inputs, req, named))
        except BlendsynthError as e:
            result.failures.append(_recipe_failure(path, where, e))
    if report and not plan:
        with report_out:
            write_json(report_out.temp_for(report), {"reports": result.reports, "failures": result.failures})
            report_out.commit()
    return result


def command_report(report: str | None, stage_paths, outputs) -> OutputSet:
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
    stage, prim, path: str, output: str | None, run: RunFlags = RunFlags(), overlay: str | None = None
) -> tuple[SynthRequest, Inputs]:
    """The job of one recipe prim of ``stage`` (opened from ``path``) writing ``output``: its request and inputs."""
    recipe, inputs = recipe_inputs(stage, prim, path, run.time)
    if not output:
        raise BlendsynthError(f"{NO_RECIPE_OUTPUT}; author one or pass --output")
    return recipe_request(recipe, inputs, output, run, overlay), inputs


def _recipe_failure(path: str, where: str, error: BlendsynthError | str) -> str:
    text = str(error)
    return text if text.startswith(path) else f"{where}: {text}"


def plan_batch(
    stage_paths, run: RunFlags = RunFlags(), output_root: str | None = None, allow_any_output: bool = False, workers: int | None = None
) -> dict:
    """What ``batch`` would run, checked as it would be: every recipe's plan (``plan_inputs``), the recipes it
    would refuse, and the time the whole batch would take on ``workers`` of this machine's kind."""
    from ..hosts.batch import collect_tasks
    from ..stage.read import open_stage

    refused: set[str] = set()
    tasks, failures = collect_tasks(stage_paths, run, output_root=output_root, allow_any_output=allow_any_output, refused=refused)
    plans, stages = [], {}
    for t in tasks:
        try:
            if t.stage_path not in stages:
                stages[t.stage_path] = open_stage(t.stage_path)
            stage = stages[t.stage_path]
            req, inputs = recipe_job(stage, stage.GetPrimAtPath(t.prim_path), t.stage_path, t.output, t.run)
            plans.append(dict(plan_inputs(inputs, req), recipe=t.where))
            failures += [_recipe_failure(t.stage_path, t.where, r) for r in plans[-1]["refusals"]]
            if plans[-1]["refusals"]:
                refused.add(t.where)
        except BlendsynthError as e:
            failures.append(_recipe_failure(t.stage_path, t.where, e))
            refused.add(t.where)
    workers = workers or os.cpu_count() or 1
    total = sum(p["time_estimate"] for p in plans)
    return {
        "recipes": plans,
        "failures": failures,
        "refused": len(refused),  # recipes (or unreadable stages), not failure lines: one line may refuse two recipes
        "workers": workers,
        "time_estimate": total / max(1, min(workers, len(plans) or 1)),
    }


def format_batch_plan(plan: dict) -> str:
    """The words of ``plan_batch``."""
    text = "".join(format_plan(p) for p in plan["recipes"])
    text += "".join(f"  refused: {f}\n" for f in plan["failures"])
    n = len([p for p in plan["recipes"] if not p["refusals"]])
    return text + (
        f"batch: {n} recipe(s) to convert, {plan['refused']} refused; about {time_text(plan['time_estimate'])} "
        f"on {plan['workers']} worker(s) of this machine's kind (rough); nothing written (--plan)\n"
    )


def recipe_request(recipe, inputs: Inputs, output: str, run: RunFlags = RunFlags(), overlay: str | None = None) -> SynthRequest:
    return SynthRequest(
        target=inputs.target.ref.text,
        training=inputs.training_texts,
        output=output,
        options=recipe.options,
        job=recipe.job,
        run=run,
        overlay=overlay,
    )
