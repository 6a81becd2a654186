"""What a job will need before it starts: its peak memory and its wall time, from its size alone.

The formulas and their measured constants (each with the benchmark it was fitted to), the label
search's size, the masks' and textures' costs read from their headers, and ``job_memory`` /
``job_time``: the two estimates of one job, counted once from what is known before any work.
"""

from __future__ import annotations

import math
from math import comb
from collections.abc import Sequence
from dataclasses import dataclass

from ..compose.labelling.cost import pool_cost
from ..compose.settings import asked_frame_terms
from ..errors import BlendsynthError
from ..geometry import kernels
from ..geometry.bp import HAMMING_TABLE_LABELS
from ..geometry.candidates import CANDIDATE_CHARACTERS, use_pruned
from ..images.textures import MeshMaps, TextureCost, texture_cost
from ..options import JobOptions, SynthOptions
from ..stage.load import Inputs
from ..threads import machine_memory, thread_count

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
#: + HAMMING_TABLE_BYTES per pair of sets up to bp.HAMMING_TABLE_LABELS (the (L, L) int8 table,
#: its float32 product and the float64 then float32 rows of the decode and polish), and the
#: samples' (S, K, K) Gram matrices, GRAM_BYTES per entry (float64, the sum of the terms' and
#: its parts: --set-size 1 at K = 120 added 0.63 GB for 2,000 x 120^2 entries, 22 bytes each).
#: The pruned search forms none of these (its lists and pool are in the per-point-character term).
EXHAUSTIVE_SAMPLE_LABEL_BYTES = 45.0
HAMMING_TABLE_BYTES = 13.0
GRAM_BYTES = 24.0


@dataclass(frozen=True, kw_only=True)
class SearchSize:
    """What the label search weighs, known before any work (``search_size``): ``labels`` candidate
    sets per sample (C(K, n_k) exhaustive, C(T, n_k) of each sample's T best characters pruned),
    each fitted over the 2^n_k - 1 faces of its simplex."""

    samples: int
    characters: int
    set_size: int
    labels: int
    pruned: bool
    transitions: bool = True  # the frame's transition term on (the options': the run may still turn it off)
    positions: bool = True  # and its position term

    @property
    def faces(self) -> int:
        return 2**self.set_size - 1


def search_size(n_points: int, options: SynthOptions, n_characters: int) -> SearchSize:
    """The label search ``options`` ask for on ``n_characters`` characters (see ``candidates.use_pruned``)."""

    size = min(options.set_size, n_characters)
    labels = comb(n_characters, size)
    pruned = use_pruned(options.label_search, labels)
    if pruned:
        labels = comb(min(CANDIDATE_CHARACTERS, n_characters), size)
    transitions, positions, edges = asked_frame_terms(options, size)  # before the run knows whether the characters share a frame
    return SearchSize(
        samples=min(options.samples, n_points),
        characters=n_characters,
        set_size=size,
        labels=labels,
        pruned=pruned,
        transitions=transitions,
        positions=positions and edges,
    )


def memory_estimate(n_points: int, n_characters: int, shapes: int = 0, support: float = 1.0, search: SearchSize | None = None) -> float:
    """Bytes a job of this size needs at its peak (see MEMORY_BASE and EXHAUSTIVE_SAMPLE_LABEL_BYTES).

    shapes : expressions and inbetweens written; support : the share of the points they move;
    search : the label search (default: the exhaustive search of the default options)
    """

    search = search or search_size(n_points, SynthOptions(), n_characters)
    searching = 0.0
    if not search.pruned:
        searching = (
            EXHAUSTIVE_SAMPLE_LABEL_BYTES * search.samples * search.labels
            + (HAMMING_TABLE_BYTES * search.labels**2 if search.labels <= HAMMING_TABLE_LABELS else 0.0)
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
#: own lists (and what else a pruned job spends beyond the other terms: fitted to the whole jobs'
#: walls), and its region rounds' ``compose.labelling.cost.pool_cost`` + TIME_PER_SHAPE_POINT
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
TIME_PRUNED_PER_SAMPLE = 3.8e-4
TIME_PER_SHAPE_POINT = 2.5e-7
TIME_PER_SHAPE_POINT_CHARACTER = 5.5e-8
TIME_PER_MASK_BYTE = 8e-9
#: ... a set's fit is compiled for n_k <= 3 (TIME_PER_SAMPLE_LABEL, which also prices the exhaustive
#: search's messages: fitted on its rows at K = 20-60, 1,140-34,220 sets); larger sets (or no
#: compiled kernel) take the numpy path, TIME_PER_SAMPLE_LABEL_FACE for each of the 2^n_k - 1 faces
#: of the simplex it tries (bench/scaling.py's set-size rows, n_k = 4 and 5 at K = 10).
TIME_PER_SAMPLE_LABEL_FACE = 6.5e-7
#: ... without the compiled belief propagation (no C compiler, or BLENDSYNTH_KERNELS=0) the pruned
#: search's first step runs the numpy lattice (TIME_PRUNED_PER_SAMPLE_NUMPY per sample, as fitted
#: while it did) and its rounds the numpy region messages and fits: POOL_NUMPY_FACTOR x their
#: compiled ``pool_cost`` (the jobs without the kernels against the plan's rounds at K = 50-200:
#: decision 018).
TIME_PRUNED_PER_SAMPLE_NUMPY = 6.0e-4
POOL_NUMPY_FACTOR = 12.0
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

    search = search or search_size(n_points, SynthOptions(), n_characters)
    compiled = search.set_size <= 3 and kernels.get("_simplex_kernel") is not None
    per_label = TIME_PER_SAMPLE_LABEL if compiled else TIME_PER_SAMPLE_LABEL_FACE * search.faces
    messages = kernels.get("_bp_kernel") is not None
    per_sample, pool_factor = (TIME_PRUNED_PER_SAMPLE, 1.0) if messages else (TIME_PRUNED_PER_SAMPLE_NUMPY, POOL_NUMPY_FACTOR)
    return (
        TIME_BASE
        + TIME_PER_POINT * n_points
        + TIME_PER_POINT_CHARACTER * n_points * n_characters
        + per_label * search.samples * search.labels
        + (
            per_sample * search.samples
            + pool_factor
            * pool_cost(n_characters, search.samples, search.set_size, n_points, True, search.transitions, search.positions).seconds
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


def job_time(inputs: Inputs, memory: MemoryEstimate) -> float:
    """``time_estimate`` of this job, from what is known before any work (``memory``: ``job_memory``'s
    count of its search, shapes, their support, its masks and textures, read once for both estimates)."""
    n, k = inputs.characters.topology.n_points, inputs.characters.n_characters
    return time_estimate(n, k, memory.shapes, memory.support, memory.search, memory.mask_pixels, memory.texture_cost)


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


@dataclass(frozen=True, kw_only=True)
class MemoryEstimate:
    """What a job needs at its peak and may use (``job_memory``), and what the count saw on the way:
    its label search, shapes and their support, its masks and textures (read once for both estimates)."""

    need: float  # bytes at the peak: ``memory_estimate`` + the masks + the textures' peak
    limit: float  # bytes allowed (--max-memory, else MEMORY_FRACTION of this machine's)
    search: SearchSize
    shapes: int  # expressions and inbetweens written
    support: float  # the share of the points they move
    masks: float = 0.0  # bytes the mask images take while read
    mask_pixels: float = 0.0  # bytes of their pixels as stored (decoding them)
    textures: float = 0.0  # the textures' peak bytes
    texture_cost: TextureCost = TextureCost()

    @property
    def fits(self) -> bool:
        return self.need <= self.limit

    def check(self, inputs: Inputs) -> float:
        """Refuse, before allocating, a job that would need more memory than allowed; returns the estimate."""
        n, k = inputs.characters.topology.n_points, inputs.characters.n_characters
        if not self.fits:
            with_masks = f", {size_text(self.masks)} of masks" if self.masks else ""
            raise BlendsynthError(
                f"{inputs.target.where()}: this job needs about {size_text(self.need)} ({n:,} points x {k} characters, "
                f"{self.shapes:,} shapes{with_masks}), more than the {size_text(self.limit)} allowed; use fewer characters, points or "
                "expressions (--expressions), smaller masks, or raise --max-memory"
            )
        return self.need


def job_memory(
    inputs: Inputs,
    limit: float | None,
    job: JobOptions = JobOptions(),
    maps: Sequence[MeshMaps] = (),
    threads: int | None = None,
    options: SynthOptions = SynthOptions(),
) -> MemoryEstimate:
    """What the job needs (its estimate, its label search, shapes, masks and the textures ``maps``
    composes) and may use (``limit``, else MEMORY_FRACTION of this machine's memory), counted before any work."""
    masks, mask_pixels = masks_cost(job)
    cost = TextureCost()
    if maps:
        from ..images.oiio import image_header

        cost = texture_cost(list(maps), image_header, inputs.characters.n_characters, job.texture_resolution, thread_count(threads))
    shapes, support = inputs.shape_sizes()
    n, k = inputs.characters.topology.n_points, inputs.characters.n_characters
    search = search_size(n, options, k)
    return MemoryEstimate(
        need=memory_estimate(n, k, shapes, support, search) + masks + cost.peak,
        limit=MEMORY_FRACTION * machine_memory() if limit is None else limit,
        search=search,
        shapes=shapes,
        support=support,
        masks=masks,
        mask_pixels=mask_pixels,
        textures=cost.peak,
        texture_cost=cost,
    )
