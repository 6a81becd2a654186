"""blendsynth: synthesize new blendshape characters from earlier ones.

Python API (numerics only, no USD loaded; the USD layer lives in ``blendsynth.stage``,
whose import registers the schemas)::

    from blendsynth import CharacterSet, Expression, SynthOptions, Topology, compose, Synthesizer

    topo = Topology.from_faces(face_counts, face_indices, n_points)
    chars = CharacterSet.build(names, neutrals, topo)
    comp = compose(chars, sculpt, SynthOptions(set_size=3))
    synth = Synthesizer(chars, comp, sculpt)
    neutral = synth.neutral()
    for shape in synth.expressions(expressions):   # streamed
        ...
"""

from .compose import compose
from .errors import BlendsynthError, InputError, OutputError, StageError
from .geometry.topology import Topology
from .model import (
    CharacterSet,
    Composition,
    Expression,
    Inbetween,
    SolverReport,
    SparseOffsets,
    SynthesizedExpression,
    SynthesizedInbetween,
    SynthResult,
)
from .options import JobOptions, RunFlags, SynthOptions, TRANSFER_MODES
from .synthesize import Synthesizer, synthesize

from .version import __version__


def __getattr__(name):
    # the session pulls in the USD pipeline: imported on first use, not by every `import blendsynth`
    if name in ("Session", "SolveResult"):
        from . import session

        return getattr(session, name)
    if name == "SCHEMAS_REGISTERED":  # (the stage layer's, registered when it is first imported)
        from . import stage

        return stage.SCHEMAS_REGISTERED
    raise AttributeError(f"module 'blendsynth' has no attribute {name!r}")


__all__ = [
    "BlendsynthError",
    "CharacterSet",
    "Composition",
    "Expression",
    "Inbetween",
    "InputError",
    "JobOptions",
    "RunFlags",
    "OutputError",
    "Session",
    "SolveResult",
    "SolverReport",
    "SparseOffsets",
    "StageError",
    "SynthOptions",
    "SynthResult",
    "SynthesizedExpression",
    "SynthesizedInbetween",
    "Synthesizer",
    "TRANSFER_MODES",
    "Topology",
    "__version__",
    "compose",
    "synthesize",
]
