"""Every option of blendsynth, declared once.

Each option is one field with an :class:`OptionSpec` in its metadata: its
default, its check, its command-line flag and help, its recipe attribute on
the stage and its USD type. From this one table come

- the ``synth`` command-line flags and their help (``add_option_flags``),
- the recipe attributes that ``convert`` reads and ``--save-recipe`` writes
  (``recipe_attribute``),
- the option properties of ``schemas/schema.usda`` (``schema_properties``,
  written by ``schemas/generate.py``),
- the option table of the README (``readme_table``; a test compares them).

:class:`SynthOptions` are the numerics' options (the Python API takes them);
:class:`JobOptions` are what a job reads (which expressions, units, region
masks): both are recipe properties and ``synth`` flags.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import MISSING, asdict, dataclass, field, fields
from typing import Any, TypeVar

from .errors import InputError
from .geometry.descriptors import DESCRIPTORS
from .images.textures import MAX_RESOLUTION, NON_FINITE_MODES

SYMMETRY_AXES = ("none", "x", "y", "z")
BP_SCHEDULES = ("sequential", "synchronous")
TRANSFER_MODES = ("screened", "direct", "edges")
LABEL_SEARCHES = ("auto", "exhaustive", "pruned")
TEXTURE_MODES = ("auto", "off")
#: Composed textures: below 16 pixels a side there is no skin to see; above ``textures.MAX_RESOLUTION``
#: (8192) no map is composed.
TEXTURE_SIZE_RANGE = (16, MAX_RESOLUTION)
RECIPE_PREFIX = "blendsynth:recipe:"
#: The largest set size: the simplex fit tries every face of a set's simplex (2^n_k - 1 of them, each
#: an n_k x n_k solve), so time doubles and more with each character added to the sets: at 6 (63
#: faces) a job over 20 characters still takes seconds, at 8 (255 faces) minutes (decision 020).
MAX_SET_SIZE = 6


#: What an option holds (its field's type is one of these).
OptionValue = bool | int | float | str | tuple[str, ...] | None
V = TypeVar("V", bound=OptionValue)


@dataclass(frozen=True, kw_only=True)
class Limits:
    """The range of a number option, as data: the command line's and the recipes' check
    (``check``) and the panel's limits in Blender (``panel_min``, ``panel_max``, ``slider_max``).

    ``min`` to ``max`` (``max`` inf: no upper bound, and no infinite value); ``whole``: whole
    numbers only; ``off``: the one value outside the range that is allowed too (0 or inf), what
    it means in ``off_means``; ``what``: how a refusal names the value (default "a number");
    ``below_max``: ``max`` itself is outside; ``slider_max``: where the panel's slider ends
    (typing goes on to ``max``)."""

    min: float
    max: float = math.inf
    whole: bool = False
    off: float | None = None
    off_means: str = ""
    what: str | None = None
    below_max: bool = False
    slider_max: float | None = None

    def _wanted(self, plain: bool) -> str:
        if self.below_max:
            return f"in [{self.min:g}, {self.max:g})"
        kind = "a whole number" if self.whole else (None if plain else self.what) or "a number"
        span = f"{kind} from {self.min:g} to {self.max:g}" if math.isfinite(self.max) else f"{kind} >= {self.min:g}"
        if self.off == 0:
            return f"0 ({self.off_means}) or {span}"
        return f"{span}, or inf" if self.off == math.inf else span

    def check(self, v: OptionValue, plain: bool = False) -> str | None:
        """What is wrong with ``v`` (``must be ..., got v``), or None; ``plain``: the value called
        a number, not ``what`` (Blender's panel, whose label and tooltip say what it is)."""
        if isinstance(v, bool) or not isinstance(v, int if self.whole else (int, float)):
            return f"must be {self._wanted(plain)}, got {v!r}"
        if self.off is not None and v == self.off:
            return None
        inside = self.min <= v and (v < self.max if self.below_max else v <= self.max)
        return None if inside and math.isfinite(v) else f"must be {self._wanted(plain)}, got {v!r}"

    @property
    def panel_min(self) -> float:
        """The least value the panel takes (the range's, or its ``off`` value below it)."""
        return min(self.min, self.off) if self.off is not None else self.min

    @property
    def panel_max(self) -> float:
        """The largest value the panel takes (the range's, or inf when inf is allowed)."""
        return max(self.max, self.off) if self.off is not None else self.max


@dataclass(frozen=True)
class OptionSpec:
    """How one option is offered: flag, help, recipe attribute, USD type and its check; and in
    Blender's panel, its ``label`` and ``tooltip`` (an artist's words: no flag, no formula)."""

    flag: str | None  # command-line flag; None = Python API only
    help: str  # one sentence; the README and the schema's doc use it too
    recipe: str | None = None  # attribute name after blendsynth:recipe:; None = not on recipes
    usd_type: str | None = None  # the schema's type; None = from the Python type of the default
    metavar: str | None = None
    choices: tuple[str, ...] | None = None
    aliases: tuple[str, ...] = ()
    check: Callable[[OptionValue], str | None] | None = None  # returns what is wrong, or None
    list_of: type | None = None  # a list-valued option (nargs="+")
    shown_default: str | None = None  # the README's default column when not the value itself
    parse: Callable[[str], OptionValue] | None = None  # command-line text -> value (ValueError says what is wrong)
    limits: Limits | None = None  # a number option's range (its check, unless ``check`` is given)
    label: str | None = None  # the panel's name for it
    tooltip: str | None = None  # the panel's tooltip
    choice_words: tuple[tuple[str, str], ...] | None = None  # the panel's (name, tooltip) of each of ``choices``, in order


def option(default: V, **spec) -> V:
    """A dataclass field of ``default`` whose metadata is its ``OptionSpec`` (``spec``: its fields;
    ``limits`` without a ``check``: the limits check it)."""
    if spec.get("limits") is not None and "check" not in spec:
        spec["check"] = spec["limits"].check
    return field(default=default, metadata={"spec": OptionSpec(**spec)})


#: Sizes are fractions of the bounding-box diagonal: below 1e-4 a size is under any mesh's
#: edge length (the screening's weights overflow), above 1e4 it acts as inf does.
SIZE_RANGE = (1e-4, 1e4)
#: Costs are relative to the sculpt's own detail; outside 1e-6..1e6 they only overflow
#: (the transition term's 2x2 systems go singular or infinite) without changing the labelling.
COST_RANGE = (1e-6, 1e6)
#: a size option's range (inf: the paper's method)
_SIZE = Limits(
    min=SIZE_RANGE[0], max=SIZE_RANGE[1], off=math.inf, what="a size (a fraction of the bounding-box diagonal; inf = the paper's method)",
    slider_max=2.0,
)  # fmt: skip


@dataclass(frozen=True)
class SynthOptions:
    """How a character is composed and synthesized (see each field's spec for its meaning)."""

    set_size: int = option(
        3,
        flag="--set-size",
        recipe="setSize",
        metavar="N_K",
        limits=Limits(min=1, max=MAX_SET_SIZE, whole=True),
        label="Characters per blend",
        tooltip=f"How many training characters are blended at each point of the new character, 1 to {MAX_SET_SIZE}: more can follow "
        "the sculpt more closely, and take much longer (with fewer characters in the library: all of them)",
        help=f"characters per candidate set, n_k, 1 to {MAX_SET_SIZE} (more than there are characters: all of them, with a note)",
    )
    alpha: float = option(
        0.002,
        flag="--alpha",
        recipe="alpha",
        metavar="A",
        limits=Limits(min=0, max=COST_RANGE[1], slider_max=0.1),
        label="Smoothness",
        tooltip="How strongly neighbouring areas keep to the same characters: higher gives larger areas from each "
        "character, lower follows the sculpt's details more closely",
        help="smoothness: cost of neighbouring samples using different characters (dimensionless: "
        "costs are relative to the training characters' own detail, so scaling every input changes nothing)",
    )
    samples: int = option(
        2000,
        flag="--samples",
        recipe="samples",
        metavar="S",
        limits=Limits(min=1, whole=True, slider_max=20000),
        label="Detail samples",
        tooltip="How many points of the sculpt the blend of characters is worked out on (all of them if the mesh has "
        "fewer): more follows smaller features, and takes longer",
        help="size of the resampled graph the labelling is solved on (all vertices if the mesh is smaller)",
    )
    descriptor: str = option(
        "edges",
        flag="--descriptor",
        aliases=("--laplacian",),
        recipe="descriptor",
        metavar="K",
        choices=DESCRIPTORS,
        label="Shape matching",
        choice_words=(
            ("Edges", "The edges around each point"),
            ("Curvature", "How the surface curves at each point, its neighbours weighed alike"),
            ("Curvature (mesh angles)", "How the surface curves at each point, its neighbours weighed by the mesh's angles"),
            ("Edges and curvature", "The edges around each point and how the surface curves there"),
            ("Edges and curvature (mesh angles)", "The edges around each point and how the surface curves there, by the mesh's angles"),
        ),
        tooltip="What is compared at each point to find the characters closest to the sculpt: the edges around it, "
        "how the surface curves there, or both",
        help="local shape matched per vertex: uniform or cotangent (the paper's Laplacian coordinates), "
        "edges (1-ring edge vectors), edges+uniform, edges+cotangent",
    )
    transition_cost: float = option(
        1.0,
        flag="--transition-cost",
        recipe="transitionCost",
        metavar="C",
        limits=Limits(min=COST_RANGE[0], max=COST_RANGE[1], off=math.inf, what="a cost (inf = off, the paper's model)", slider_max=10.0),
        label="Gradual blends",
        tooltip="How readily the blend of characters may change gradually across an area, as painting masks between "
        "characters does: lower lets it change more; inf keeps each area's blend constant. Turned off, with a note, "
        "for characters that are not placed alike",
        help="how readily the composition explains the sculpt by a mix that changes across a region, as painting "
        "masks between characters does: the cost of that change relative to the sculpt's own detail; inf = the "
        "paper's model (a mix constant over each region); off, with a note, for characters that do not share one frame",
    )
    compare_positions_above: float = option(
        1.0,
        flag="--compare-positions-above",
        recipe="comparePositionsAbove",
        metavar="SIZE",
        limits=_SIZE,
        label="Compare positions above",
        tooltip="Characters are told apart by where the sculpt's surface lies for forms larger than this (a fraction "
        "of the sculpt's size), and by its local shape for smaller ones, so a rough sculpt's broad bumps do not read "
        "as another character; inf: local shape only. Turned off, with a note, for characters that are not placed alike",
        help="the composition tells the characters apart by where the sculpt's surface lies at sizes above SIZE (a "
        "fraction of the bounding-box diagonal) and by its local shape below it, so a rough sculpt's broad bumps do not "
        "read as another character; inf = local shape only (the paper); off, with a note, for characters that do "
        "not share one frame",
    )
    neutral_transitions: bool = option(
        False,
        flag="--neutral-transitions",
        recipe="neutralTransitions",
        label="Neutral follows gradual blends",
        tooltip="The new neutral also takes the shape that gradual blends add where they were found: closer to a "
        "sculpt painted between characters, further from a plain blend of them",
        help="the neutral also takes the shape that changing mixes add where the composition found them "
        "(--transition-cost): closer to a sculpt painted between characters, further from a plain blend of "
        "their edges",
    )
    align: bool = option(
        False,
        flag="--align",
        recipe="align",
        label="Align characters",
        tooltip="Turn and move each training character onto the sculpt first (only for characters modelled facing "
        "another way: their expressions turn with them)",
        help="rigidly pre-align each character to the sculpt (only for characters authored in other "
        "orientations: it rotates their expression deltas too)",
    )
    keep_sculpt_above: float = option(
        0.5,
        flag="--keep-sculpt-above",
        recipe="keepSculptAbove",
        metavar="SIZE",
        limits=_SIZE,
        label="Keep sculpt above",
        tooltip="The new neutral keeps the sculpt's forms larger than this (a fraction of the sculpt's size) and takes "
        "the training characters' finer detail; inf: only each part's position comes from the sculpt",
        help="the neutral keeps the sculpt's proportions at sizes above SIZE (a fraction of the sculpt's "
        "bounding-box diagonal) and takes the training characters' local shape below it; inf = the paper's "
        "pure integration (only each part's position comes from the sculpt)",
    )
    transfer: str = option(
        "screened",
        flag="--transfer",
        recipe="transfer",
        metavar="M",
        choices=TRANSFER_MODES,
        label="Expression transfer",
        choice_words=(
            ("Screened", "The expressions follow the new face's shape, held close to the characters' blended movement"),
            ("Direct", "The characters' movements blended"),
            ("Edges", "The expressions follow the new face's shape only"),
        ),
        tooltip="How the expressions are made for the new face: screened (they follow its shape, held close to the "
        "characters' blended movement), direct (the characters' movements blended), edges (they follow its shape only)",
        help="expressions: screened (edge integration pulled toward the direct blend), direct (blend of "
        "offsets), edges (the paper's pure edge integration)",
    )
    screen: float = option(
        0.1,
        flag="--screen",
        recipe="screen",
        metavar="MU",
        limits=Limits(min=COST_RANGE[0], max=COST_RANGE[1], slider_max=10.0),
        label="Screened closeness",
        tooltip="With screened expression transfer: how closely the expressions keep to the characters' blended movement (higher: closer)",
        help="weight of the direct blend in the screened transfer",
    )
    confidence: float = option(
        2.0,
        flag="--confidence",
        recipe="confidence",
        metavar="TAU",
        limits=Limits(min=1, max=COST_RANGE[1], off=0, off_means="off", slider_max=10.0),
        label="Seam repair",
        tooltip="Points that fit the sculpt more than this many times worse than the typical point take their blend "
        "from better-fitting neighbours, which mends seams between characters; 0: off",
        help="samples fitting worse than TAU x the median take their weights from better-fitting "
        "neighbours (seams between characters); 0 = off, as the paper",
    )
    symmetry: str = option(
        "none",
        flag="--symmetry",
        recipe="symmetry",
        metavar="AXIS",
        choices=SYMMETRY_AXES,
        label="Symmetry",
        choice_words=(
            ("Off", "The new character as the characters make it"),
            ("X (left and right)", "Mirror-symmetric across the plane through the sculpt's centre that faces X"),
            ("Y", "Mirror-symmetric across the plane through the sculpt's centre that faces Y"),
            ("Z", "Mirror-symmetric across the plane through the sculpt's centre that faces Z"),
        ),
        tooltip="Make the new character mirror-symmetric across the plane through the sculpt's centre that faces this "
        "axis (x: left and right): blends and neutral alike on both sides, expressions keep their sides; "
        "the sculpt's mesh must be symmetric",
        help="make the result mirror-symmetric across the plane normal to AXIS through the sculpt's centre: "
        "weights and labels equal on mirrored vertices, a symmetric neutral (the training characters' own "
        "asymmetries averaged out); expressions keep their sides; the sculpt's mesh must be symmetric",
    )
    label_search: str = option(
        "auto",
        flag="--label-search",
        recipe="labelSearch",
        metavar="MODE",
        choices=LABEL_SEARCHES,
        label="Character search",
        choice_words=(
            ("Auto", "Every blend up to 20 characters blended in threes, only the best-fitting ones beyond"),
            ("Every blend", "Every blend of characters at each point"),
            ("Best-fitting", "Only blends of the characters that fit each point best: fast with a large library"),
        ),
        tooltip="Which blends of characters are tried at each point: every one, or only blends of the characters "
        "that fit there best (fast with a large library); auto: every one up to 20 characters blended in threes",
        help="which candidate sets each sample weighs: exhaustive (every set of n_k characters, as the paper), "
        "pruned (the sets of its 8 best-fitting characters, then rounds in which neighbouring regions share "
        "their sets: time and memory about linear in the number of characters), auto (exhaustive up to 1,140 sets, 20 "
        "characters in sets of 3; pruned above)",
    )
    bp_iterations: int = option(60, flag=None, limits=Limits(min=0, whole=True), help="belief propagation: most iterations")
    bp_damping: float = option(
        0.3,
        flag=None,
        limits=Limits(min=0, max=1, below_max=True),
        help="belief propagation: message damping (synchronous schedule only)",
    )
    bp_schedule: str = option(
        "sequential",
        flag=None,
        choices=BP_SCHEDULES,
        help="belief propagation: sequential (colour-ordered forward/backward passes, only senders whose "
        "inputs moved) or synchronous (every message each iteration, damped)",
    )

    def __post_init__(self):
        check_values(self)

    def to_dict(self) -> dict[str, Any]:
        """The options as JSON (a report's and the provenance's "parameters")."""
        return asdict(self)


def _expressions_check(v):
    if v is None:
        return None
    if not isinstance(v, (list, tuple)) or not all(isinstance(e, str) and e for e in v):
        return f"must be a list of expression names, got {v!r}"
    return None


@dataclass(frozen=True)
class JobOptions:
    """What a job reads besides the numerics' options: expressions, units, region masks."""

    expressions: tuple[str, ...] | None = option(
        None,
        flag="--expressions",
        recipe="expressions",
        usd_type="string[]",
        metavar="NAME",
        list_of=str,
        check=_expressions_check,
        shown_default="all",
        label="Expressions",
        tooltip="Make only these expressions, names separated by spaces (empty: every expression any character has)",
        help="synthesize only these expressions (default: all that any character has)",
    )
    convert_units: bool = option(
        False,
        flag="--convert-units",
        recipe="convertUnits",
        label="Convert units",
        tooltip="Convert characters made in other units or with another up axis into the sculpt's instead of refusing them",
        help="convert characters in another metersPerUnit / upAxis to the sculpt's instead of refusing them",
    )
    region_mask: str | None = option(
        None,
        flag="--region-mask",
        recipe="regionMask",
        label="Region mask",
        tooltip="An image painted in the characters' UV space that says which characters may be used where: an EXR "
        "with a channel named after each character (1: allowed there, 0: not), or a greyscale image with a region "
        "character (white: from that character)",
        usd_type="asset",
        metavar="IMAGE",
        shown_default="none",
        help="constrain which characters may be used where, painted in UV space (see Pictures)",
    )
    region_character: str | None = option(
        None,
        flag="--region-character",
        recipe="regionCharacter",
        label="Region character",
        tooltip="With a greyscale region mask: the character its white areas must come from",
        usd_type="string",
        metavar="NAME",
        shown_default="none",
        help="with a greyscale --region-mask: the character its white regions must come from",
    )
    lock: str | None = option(
        None,
        flag="--lock",
        recipe="lock",
        label="Keep from result",
        tooltip="A previous result (a USD file) whose blend of characters is kept inside the keep mask: only the rest is worked out again",
        usd_type="asset",
        metavar="PREVIOUS.usd",
        shown_default="none",
        help="a previous result whose weights and labels are kept inside --lock-mask (re-solve only the rest)",
    )
    lock_mask: str | None = option(
        None,
        flag="--lock-mask",
        recipe="lockMask",
        label="Keep mask",
        tooltip="The area of the previous result to keep, painted white in UV space (greyscale, as a region mask)",
        usd_type="asset",
        metavar="IMAGE",
        shown_default="none",
        help="with --lock: the region to keep, painted white in UV space (greyscale, as the region masks)",
    )

    textures: str = option(
        "auto",
        flag="--textures",
        recipe="textures",
        metavar="MODE",
        choices=TEXTURE_MODES,
        label="Skin textures",
        choice_words=(
            ("Auto", "Compose them where the characters have skin textures"),
            ("Off", "No skin textures"),
        ),
        tooltip="Compose the new character's skin textures (colour, normal, roughness) from the training characters' "
        "materials: auto (where they have them) or off",
        help="compose the new character's skin textures (diffuse, normal, roughness) from the characters' UsdPreviewSurface "
        "materials: auto (where they have them) or off",
    )
    texture_resolution: int = option(
        0,
        flag="--texture-resolution",
        recipe="textureResolution",
        metavar="PIXELS",
        limits=Limits(min=TEXTURE_SIZE_RANGE[0], max=TEXTURE_SIZE_RANGE[1], whole=True, off=0, off_means="the characters' size"),
        label="Texture size",
        tooltip=f"The largest side of a composed texture in pixels, 16 to {MAX_RESOLUTION}: a larger map is made at this "
        "size, a smaller one at its own; 0: each map at its characters' largest",
        shown_default="the characters'",
        help=f"the largest side of a composed texture in pixels, 16 to {MAX_RESOLUTION}: a larger map is composed at this size, "
        f"a smaller one at its own (default 0: each map at its characters' largest, up to {MAX_RESOLUTION})",
    )
    non_finite_texels: str = option(
        "refuse",
        flag="--non-finite-texels",
        recipe="nonFiniteTexels",
        metavar="MODE",
        choices=NON_FINITE_MODES,
        label="Broken texture pixels",
        choice_words=(
            ("Refuse", "Stop, naming the file"),
            ("Skip", "Leave that character out of that map, with a warning"),
        ),
        tooltip="When a character's float texture (EXR, TIFF) has pixels that are not numbers, infinite or out of "
        "range: refuse (stop, naming the file) or skip (leave that character out of that map, with a warning)",
        help="a character's float texture map (EXR, TIFF) with NaN, inf or texels beyond +-65504 (no colour, normal or roughness holds them): refuse (the job fails, naming the file) "
        "or skip (that character is left out of that map, with a warning; float maps are then read once more before the blend)",
    )

    def __post_init__(self):
        check_values(self)
        if (self.lock is None) != (self.lock_mask is None):
            raise InputError("--lock and --lock-mask go together: the previous result, and the region of it to keep")
        if self.region_character is not None and self.region_mask is None:
            raise InputError(
                "--region-character needs --region-mask: the greyscale image whose white regions must come from that character"
            )


def whole_number(lo: int, hi: int) -> Callable[[str], int]:
    """A parser of whole numbers from ``lo`` to ``hi`` (raises ValueError saying what is wrong)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise ValueError(f"must be a whole number from {lo} to {hi}, got {text!r}") from None
        if not lo <= value <= hi:
            raise ValueError(f"must be a whole number from {lo} to {hi}, got {value}")
        return value

    return parse


def memory_size(text: str) -> float:
    """'8G', '512M', '1.5GB', '2000000000' -> bytes."""
    t = text.strip().upper().removesuffix("B")
    scale = {"K": 1e3, "M": 1e6, "G": 1e9, "T": 1e12}.get(t[-1:], 1.0)
    try:
        value = float(t[:-1] if t[-1:] in "KMGT" else t) * scale
    except ValueError:
        raise ValueError(f"must be a size such as 8G or 512M, got {text!r}") from None
    if not value > 0 or value == math.inf:
        raise ValueError(f"must be a size > 0 such as 8G or 512M, got {text!r}")
    return value


def _frame(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"must be a frame number, got {text!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"must be a finite frame number, got {text!r}")
    return value


def _optional(check):
    return lambda v: None if v is None else check(v)


THREADS_RANGE = (1, 256)


@dataclass(frozen=True)
class RunFlags:
    """How a job runs, whatever it composes: the flags that mean the same for ``synth``, ``watch``,
    ``convert`` and ``batch`` (and ``SynthRequest``, ``convert_recipes``, ``run_batch``,
    ``watch_and_resolve`` and ``Session`` in Python), declared here once. None of them changes
    the bytes written for the same inputs (``time`` picks which inputs: the frame read)."""

    time: float | None = option(
        None,
        flag="--time",
        metavar="FRAME",
        parse=_frame,
        check=_optional(
            lambda v: (
                None
                if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                else f"must be a finite frame number, got {v!r}"
            )
        ),
        help="read time-sampled points at this frame (default: the default time)",
    )
    strict: bool = option(False, flag="--strict", help="treat warnings as failures (exit 1, nothing written)")
    max_memory: float | None = option(
        None,
        flag="--max-memory",
        metavar="SIZE",
        parse=memory_size,
        check=_optional(Limits(min=1).check),
        help="refuse, before any work, a job estimated to need more memory than SIZE (8G, 512M; default 75% of this machine's)",
    )
    threads: int | None = option(
        None,
        flag="--threads",
        metavar="N",
        parse=whole_number(*THREADS_RANGE),
        check=_optional(Limits(min=THREADS_RANGE[0], max=THREADS_RANGE[1], whole=True).check),
        help=(
            "synthesize up to N shapes at once and make the factorizations in the background (default: the CPUs this process "
            "may use, up to 8, for meshes of 20,000 points or more, else 1); the files written are byte-identical for any N"
        ),
    )

    def __post_init__(self):
        check_values(self)


OPTION_CLASSES = (SynthOptions, JobOptions)


def specs(cls: type | None = None) -> Iterator[tuple[type, str, OptionValue, OptionSpec]]:
    """(class, field name, default, spec) of every option, in declaration order."""
    for c in (cls,) if cls else OPTION_CLASSES:
        for f in fields(c):
            yield c, f.name, (None if f.default is MISSING else f.default), f.metadata["spec"]


def check_value(name: str, spec: OptionSpec, value) -> str | None:
    """What is wrong with ``value`` for this option, or None."""
    if spec.choices is not None and value not in spec.choices:
        return f"must be one of {', '.join(spec.choices)}; got {value!r}"
    return spec.check(value) if spec.check else None


def check_values(obj) -> None:
    for _, name, _, spec in specs(type(obj)):
        bad = check_value(name, spec, getattr(obj, name))
        if bad:
            raise InputError(f"{name} {bad}")


def recipe_attribute(spec: OptionSpec) -> str | None:
    return RECIPE_PREFIX + spec.recipe if spec.recipe else None


def usd_type(default, spec: OptionSpec) -> str:
    """The schema type: double for floats, so values round-trip exactly."""
    if spec.usd_type:
        return spec.usd_type
    return {bool: "bool", int: "int", float: "double", str: "token"}[type(default)]


def shown_default(default, spec: OptionSpec) -> str:
    if spec.shown_default is not None:
        return spec.shown_default
    if isinstance(default, bool):
        return "off" if not default else "on"
    if isinstance(default, str):
        return f"`{default}`"
    return f"{default:g}" if isinstance(default, float) else str(default)


def readme_table() -> str:
    """The README's option table (rows for every option offered on the command line)."""
    rows = ["| option | default | recipe attribute | meaning |", "| --- | --- | --- | --- |"]
    for _, _name, default, spec in specs():
        if not spec.flag:
            continue
        flag = ", ".join(f"`{f}`" for f in (spec.flag, *spec.aliases))
        if spec.metavar and not isinstance(default, bool):
            flag = ", ".join(f"`{f} {spec.metavar}{' ...' if spec.list_of else ''}`" for f in (spec.flag, *spec.aliases))
        attr = f"`{recipe_attribute(spec)}`" if spec.recipe else "-"
        rows.append(f"| {flag} | {shown_default(default, spec)} | {attr} | {spec.help} |")
    return "\n".join(rows) + "\n"


def _usda_value(default, kind: str) -> str | None:
    if default is None:
        return None
    if kind == "bool":
        return "true" if default else "false"
    if kind in ("token", "string"):
        return f'"{default}"'
    return repr(default)


def schema_properties(indent: str = "    ") -> str:
    """The recipe option properties of schema.usda, in declaration order."""
    out = []
    for _, _name, default, spec in specs():
        if not spec.recipe:
            continue
        kind = usd_type(default, spec)
        value = _usda_value(default, kind)
        head = f"{indent}uniform {kind} {recipe_attribute(spec)}" + (f" = {value}" if value is not None else "") + " ("
        lines = [head]
        if spec.choices:
            lines.append(f"{indent}    allowedTokens = [{', '.join(repr(c).replace(chr(39), chr(34)) for c in spec.choices)}]")
        doc = spec.help[0].upper() + spec.help[1:] + "."
        lines.append(f'{indent}    doc = """{doc}"""')
        lines.append(f"{indent})")
        out.append("\n".join(lines))
    return "\n".join(out) + "\n"
