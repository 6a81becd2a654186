"""Stage to stage, as the paper reads: read -> (align) -> compose -> synthesize -> author.

This is what the command line and pipeline hooks call. It returns a report
(plain data, JSON-ready) and never leaves a partial output: the result is
built in memory and written atomically at the very end, after ``strict`` had
its say.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from .version import __version__
from .compose import compose
from .errors import BlendsynthError
from .options import SynthOptions
from .stage.load import load_inputs
from .stage.write import AssetWriter, check_output_path
from .synthesize import Synthesizer

Progress = Callable[[str, float], None]


class StrictWarningsError(BlendsynthError):
    """--strict: warnings were raised, so nothing was written."""


@dataclass
class SynthRequest:
    """One synthesis job: where from, where to, how."""

    target: str
    training: Sequence[str]
    output: str
    options: SynthOptions = field(default_factory=SynthOptions)
    expressions: Sequence[str] | None = None
    time: float | None = None
    convert_units: bool = False
    name: str | None = None
    strict: bool = False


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


def _name_from_output(path: str) -> str:
    return os.path.splitext(os.path.basename(path))[0] or "Character"


def synth_stages(req: SynthRequest, progress: Progress = lambda stage, fraction: None) -> dict:
    """Run one job; returns the report (see README, "--report")."""
    timings: dict[str, float] = {}
    t0 = clock = time.perf_counter()

    def lap(name: str):
        nonlocal clock
        now = time.perf_counter()
        timings[name] = now - clock
        clock = now

    progress("read", 0.0)
    inputs = load_inputs(req.target, req.training, time=req.time, convert_units=req.convert_units, expressions=req.expressions)
    check_output_path(req.output, inputs)
    warnings = list(inputs.warnings)
    lap("read")

    progress("compose", 0.0)
    comp = compose(inputs.characters, inputs.target_points, req.options, progress)
    warnings += comp.report.warnings
    lap("compose")

    progress("synthesize", 0.0)
    synth = Synthesizer(inputs.characters, comp, inputs.target_points, req.options)
    neutral = synth.neutral()
    writer = AssetWriter(inputs, comp, neutral, req.name or _name_from_output(req.output))
    names = inputs.expression_names
    with_normals = {
        e for e, per_char in inputs.plan.items() if any(s.has_normal_offsets for m in per_char.values() for s in m.values())
    }
    authoring: dict[str, float] = {}
    for j, shape in enumerate(synth.expressions(_timed(inputs.expressions(names), timings, "read_expressions"))):
        warnings += list(shape.warnings)
        t = time.perf_counter()
        writer.add_expression(shape, normal_offsets=shape.name in with_normals)
        authoring["author"] = authoring.get("author", 0.0) + time.perf_counter() - t
        progress("synthesize", (j + 1) / max(1, len(names)))
    lap("synthesize")
    # the loop interleaves reading, synthesis and authoring: report them apart
    timings["synthesize"] -= timings.get("read_expressions", 0.0) + authoring.get("author", 0.0)
    timings["author_expressions"] = authoring.get("author", 0.0)

    report = {
        "blendsynth": __version__,
        "inputs": {"target": req.target, "training": list(req.training)},
        "characters": list(inputs.characters.names),
        "meshes": inputs.mesh_paths,
        "points": int(inputs.characters.topology.n_points),
        "expressions": names,
        "parameters": req.options.to_dict(),
        "solver": comp.report.to_dict(),
        "warnings": warnings,
        "output": req.output,
    }
    if req.strict and warnings:
        raise StrictWarningsError(f"--strict: {len(warnings)} warning(s), nothing written; first: {warnings[0]}")
    progress("write", 0.0)
    provenance = {k: report[k] for k in ("blendsynth", "inputs", "characters", "parameters", "solver", "warnings")}
    summary = writer.save(req.output, provenance)
    lap("write")
    timings["total"] = time.perf_counter() - t0
    report["timings"] = timings
    report["written"] = {
        "meshes": summary.meshes,
        "blend_shapes": summary.blend_shapes,
        "inbetweens": summary.inbetweens,
        "sparse_shapes": summary.sparse_shapes,
        "frames": summary.frames,
        "normal_offsets_recomputed_for": sorted(with_normals),
    }
    return report
