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

import importlib
import sys
import types

from .errors import BlendsynthError, InputError, OutputError, StageError
from .version import __version__

#: The API's names and the module each comes from, imported on first use: ``import blendsynth``
#: (which every ``blendsynth.*`` import, the command line's among them, runs first) loads no
#: numpy, scipy or USD, so the command line's handlers are in place before the heavy imports
#: (a Ctrl-C in its first second is its one line, not a traceback from inside an import).
_LAZY = {
    "compose": ".compose",
    "Topology": ".geometry.topology",
    **dict.fromkeys(
        (
            "CharacterSet",
            "Composition",
            "Expression",
            "Inbetween",
            "SolverReport",
            "SparseOffsets",
            "SynthesizedExpression",
            "SynthesizedInbetween",
            "SynthResult",
        ),
        ".model",
    ),
    **dict.fromkeys(("JobOptions", "RunFlags", "SynthOptions", "TRANSFER_MODES"), ".options"),
    **dict.fromkeys(("Synthesizer", "synthesize"), ".synthesize"),
    # the session pulls in the USD pipeline
    **dict.fromkeys(("Session", "SolveResult"), ".job.session"),
    "SCHEMAS_REGISTERED": ".stage",  # (the stage layer's, registered when it is first imported)
}


def __getattr__(name):
    if name not in _LAZY:
        raise AttributeError(f"module 'blendsynth' has no attribute {name!r}")
    value = getattr(importlib.import_module(_LAZY[name], __name__), name)
    if name != "SCHEMAS_REGISTERED":  # (a flag the stage layer may still change)
        globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


class _Package(types.ModuleType):
    """``blendsynth.compose`` and ``blendsynth.synthesize`` are the functions, as they were when this
    package imported them eagerly: importing the submodules of the same names (the pipeline does)
    must not rebind the package's attribute to the module (``sys.modules`` still has it)."""

    def __setattr__(self, name, value):
        if name in ("compose", "synthesize") and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package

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
