"""The one set of options shared by the Python API, the command line and (later) the recipe schema."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from .errors import InputError
from .geometry.descriptors import DESCRIPTORS

TRANSFER_MODES = ("screened", "direct", "edges")


@dataclass(frozen=True)
class SynthOptions:
    """How a character is composed and synthesized.

    set_size : n_k, characters per candidate set (1 <= n_k <= number of characters)
    alpha : weight of the Hamming smoothness between neighbouring samples,
        dimensionless (costs are normalised by the target's own detail energy)
    samples : size of the resampled graph the MRF is solved on (all vertices
        when the mesh is smaller)
    descriptor : local shape descriptor matched per vertex, one of ``DESCRIPTORS``
        (``uniform``/``cotangent`` are the paper's Laplacian coordinates)
    align : rigidly pre-align each training character to the target
    fidelity : lambda, pull of the synthesized neutral toward the sculpt (0 = the paper)
    transfer : how expressions are synthesized: ``screened`` (edge integration
        pulled toward the direct blend with weight ``screen``), ``direct``
        (blend of offsets) or ``edges`` (the paper's pure edge integration)
    screen : mu of the screened transfer, relative to the graph Laplacian
    confidence : tau; samples whose best fit is worse than tau times the median
        sample's take their weights from better-fitting neighbours along the
        surface (0 = every sample keeps its own fit, as in the paper)
    bp_iterations, bp_damping : belief propagation limits
    """

    set_size: int = 3
    alpha: float = 0.002
    samples: int = 2000
    descriptor: str = "edges"
    align: bool = False
    fidelity: float = 0.0
    transfer: str = "screened"
    screen: float = 0.1
    confidence: float = 2.0
    bp_iterations: int = 60
    bp_damping: float = 0.3

    def __post_init__(self):
        def need(ok: bool, what: str):
            if not ok:
                raise InputError(what)

        need(isinstance(self.set_size, int) and self.set_size >= 1, f"set_size must be an integer >= 1, got {self.set_size!r}")
        need(self.alpha >= 0, f"alpha must be >= 0, got {self.alpha}")
        need(isinstance(self.samples, int) and self.samples >= 1, f"samples must be an integer >= 1, got {self.samples!r}")
        need(self.descriptor in DESCRIPTORS, f"descriptor must be one of {', '.join(DESCRIPTORS)}; got {self.descriptor!r}")
        need(self.fidelity >= 0, f"fidelity must be >= 0, got {self.fidelity}")
        need(self.transfer in TRANSFER_MODES, f"transfer must be one of {', '.join(TRANSFER_MODES)}; got {self.transfer!r}")
        need(self.screen > 0, f"screen must be > 0, got {self.screen}")
        need(self.confidence == 0 or self.confidence >= 1, f"confidence must be 0 (off) or >= 1, got {self.confidence}")
        need(isinstance(self.bp_iterations, int) and self.bp_iterations >= 0, f"bp_iterations must be an integer >= 0, got {self.bp_iterations!r}")
        need(0 <= self.bp_damping < 1, f"bp_damping must be in [0, 1), got {self.bp_damping}")

    def to_dict(self) -> dict:
        return asdict(self)
