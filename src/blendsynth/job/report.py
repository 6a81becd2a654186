"""A job's report: what ``--report`` writes as JSON, and what each file the job writes records of it.

``JobReport`` holds the inputs, the parameters, the solver's report, the warnings and notes, the
timings, the estimates and what was written; ``to_json`` is the ``--report`` file (its keys as they
have always been), ``provenance`` the part a written file keeps (what made it, never when or how fast).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, MutableMapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeAlias

from ..errors import OutputError
from ..model import SolverReport
from .rig import RigReport

#: A value as JSON holds it.
Json: TypeAlias = "str | int | float | bool | None | Sequence[Json] | Mapping[str, Json]"

#: What a result written from a quick warm solve records (``provenance["preview"]``).
PREVIEW_NOTE = (
    "a quick warm solve, written while the sculpt was changing (its expressions blended directly); "
    "the exact result (what blendsynth synth writes) replaces it once the sculpt stops changing"
)


@dataclass(frozen=True)
class JobInputs:
    """Where the geometry comes from (the same for synth and convert of its --save-recipe): the
    target's and each training character's file and prim (``asset_ref``)."""

    target: str
    training: list[str]


@dataclass(kw_only=True)
class Written:
    """What a job wrote: the result's meshes, shapes and frames (``stage.write.WriteSummary``), and every file."""

    normal_offsets_recomputed_for: list[str]  # the expressions whose normal offsets were recomputed
    meshes: int = 0
    blend_shapes: int = 0
    inbetweens: int = 0
    sparse_shapes: int = 0
    frames: int = 0
    files: list[str] = field(default_factory=list)


@dataclass(kw_only=True)
class JobReport:
    """A job's report (see the module's docstring); ``run_job`` returns it, ``to_json`` is its file."""

    #: What a file records: what made it, never when or how fast (the same job writes the same
    #: bytes; timings, the shared pool's work and host details stay in the --report JSON).
    PROVENANCE_KEYS = ("blendsynth", "inputs", "characters", "parameters", "solver", "warnings", "rig")

    blendsynth: str  # the version that made it
    inputs: JobInputs
    target: str  # as the job named it (a recipe: its prim)
    characters: list[str]
    meshes: list[str]
    points: int
    expressions: list[str]
    parameters: Mapping[str, Json]  # ``SynthOptions.to_dict``
    solver: SolverReport  # its ``to_dict`` in the JSON
    warnings: list[str]
    notes: list[str]
    output: str
    solve: str  # "exact" (what synth composes) or "quick" (a warm solve, written as a preview)
    timings: MutableMapping[str, float]  # seconds of each step, in the order they ran
    written: Written
    rig: RigReport | None = None
    memory_estimate: float = 0.0
    time_estimate: float = 0.0

    def to_json(self) -> dict[str, Any]:
        """The ``--report`` file: the keys in the order they have always had."""
        out: dict[str, Any] = {
            "blendsynth": self.blendsynth,
            "inputs": {"target": self.inputs.target, "training": list(self.inputs.training)},
            "target": self.target,
            "characters": self.characters,
            "meshes": self.meshes,
            "points": self.points,
            "expressions": self.expressions,
            "parameters": self.parameters,
            "solver": self.solver.to_dict(),
            "warnings": self.warnings,
            "notes": self.notes,
            "output": self.output,
            "solve": self.solve,
            "timings": dict(self.timings),
            "written": _written_json(self.written),
        }
        if self.rig is not None:
            out["rig"] = self.rig.to_json()
        out["memory_estimate"] = self.memory_estimate
        out["time_estimate"] = self.time_estimate
        return out

    def provenance(self, at: str) -> Mapping[str, Json]:
        """The provenance of the file at ``at``: its inputs relative to that file's folder, so
        previews and checks find them from any working folder, and they move with the file;
        a result of a quick warm solve says it is a preview."""
        from ..stage.refs import anchored_ref

        data = self.to_json()
        out = {k: data[k] for k in self.PROVENANCE_KEYS if k in data}
        out["solver"] = {k: v for k, v in out["solver"].items() if k not in ("timings", "pool")}  # pool: its seconds and counts
        if self.solve != "exact":
            out["preview"] = PREVIEW_NOTE
        out["inputs"] = {"target": anchored_ref(self.inputs.target, at), "training": [anchored_ref(t, at) for t in self.inputs.training]}
        return out


def _written_json(w: Written) -> dict[str, Any]:
    return {
        "normal_offsets_recomputed_for": w.normal_offsets_recomputed_for,
        "meshes": w.meshes,
        "blend_shapes": w.blend_shapes,
        "inbetweens": w.inbetweens,
        "sparse_shapes": w.sparse_shapes,
        "frames": w.frames,
        "files": w.files,
    }


def write_json(path: str, data: Json) -> None:
    """``data`` as JSON at ``path``, flushed to the disk (a full disk is an OutputError naming ``path``:
    an OutputSet names its destination instead)."""
    try:
        with open(path, "w") as f:
            json.dump(data, f, indent=2)
            f.flush()
            os.fsync(f.fileno())
    except OSError as e:
        raise OutputError(f"{path}: cannot be written ({e.strerror or e}); previous outputs kept") from None
