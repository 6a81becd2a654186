"""``scene.blendsynth``: the panel's settings, saved with the .blend file.

What to synthesize from (``training_dir``, a folder of USD characters, or ``training_collection``),
the sculpt, the result, and the job's options: one Blender property per option of the table in
``blendsynth.options`` (its label, tooltip and limits), generated here, never written out by hand.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import bpy

from ...errors import InputError
from ...options import JobOptions, OptionSpec, SynthOptions, specs

#: options of the table the panel does not offer (field -> the value Blender's job always uses), and why
FIXED_IN_BLENDER = {
    # Blender's scene has one unit and up axis, and its USD importer converts every file into them:
    # the library is converted into the sculpt's units the same way (the job always converts)
    "convert_units": True,
}
#: Blender's float properties hold single precision: a value is read back at the 7 significant
#: digits single precision keeps, so 0.002 typed (or defaulted) is 0.002 to the job, as on the command line
FLOAT_DIGITS = 7


#: an IntProperty's largest value (Blender's ints are 32-bit)
INT_MAX = 2**31 - 1


def _number_limits(name: str, spec: OptionSpec, whole: bool) -> dict[str, float]:
    """The panel's hard and soft limits of a number option: its ``Limits`` (the command line's check)."""
    lim = spec.limits
    if lim is None:
        raise TypeError(f"option {name}: a number with no limits in blendsynth.options; give it limits=Limits(...)")
    lo, hi = lim.panel_min, lim.panel_max
    slider = min(hi, lim.slider_max) if lim.slider_max is not None else hi
    if whole:
        hi, slider = min(hi, INT_MAX), min(slider, INT_MAX)
        return {"min": int(lo), "max": int(hi), "soft_min": int(lo), "soft_max": int(slider)}
    return {"min": lo, "max": hi, "soft_min": lo, "soft_max": slider if math.isfinite(slider) else lim.max}


def click(default: float) -> float:
    """What one click of a number field's arrows adds: the power of ten of the option's default
    (0.001 for Smoothness's 0.002, 1 for a cost of 1), 0.01 for a default of 0 or inf (Blender's
    FloatProperty ``step`` is in hundredths of it)."""
    return 10.0 ** math.floor(math.log10(abs(default))) if default and math.isfinite(default) else 0.01


def option_property(name: str, default: Default, spec: OptionSpec) -> bpy.props._PropertyDeferred:
    """The Blender property of one option (a ``bpy.props`` deferred property): the option's
    ``label`` and ``tooltip`` (an artist's words), its ``limits`` as the panel's."""
    if not spec.label or not spec.tooltip:
        raise TypeError(f"option {name}: no label or tooltip for Blender's panel in blendsynth.options; give it both")
    kw = {"name": spec.label, "description": spec.tooltip}
    if isinstance(default, bool):
        return bpy.props.BoolProperty(default=default, **kw)
    if spec.choices:
        if spec.choice_words is None or len(spec.choice_words) != len(spec.choices):
            raise TypeError(
                f"option {name}: no choice_words (a name and tooltip for each choice) for Blender's panel in blendsynth.options"
            )
        items = [(c, word, tip) for c, (word, tip) in zip(spec.choices, spec.choice_words)]
        return bpy.props.EnumProperty(items=items, default=default, **kw)
    if spec.list_of is str:
        return bpy.props.StringProperty(default="", **kw)
    if isinstance(default, int):
        return bpy.props.IntProperty(default=default, **_number_limits(name, spec, True), **kw)
    if isinstance(default, float):
        return bpy.props.FloatProperty(default=default, precision=4, step=100 * click(default), **_number_limits(name, spec, False), **kw)
    if default is None or isinstance(default, str):
        sub = "FILE_PATH" if spec.usd_type == "asset" else "NONE"
        return bpy.props.StringProperty(default=default or "", subtype=sub, **kw)
    raise TypeError(f"option {name}: no Blender property for a {type(default).__name__} default")


#: what an option's default can be (the table's types)
Default = bool | int | float | str | tuple[str, ...] | None


@dataclass(frozen=True, kw_only=True)
class PanelOption:
    """One option of the table that the panel offers: its options class, field, default and spec."""

    owner: type
    name: str
    default: Default
    spec: OptionSpec


def panel_options() -> list[PanelOption]:
    """The options the panel offers, in the table's order."""
    return [PanelOption(owner=c, name=n, default=d, spec=s) for c, n, d, s in specs() if s.flag and n not in FIXED_IN_BLENDER]


def inf_toggle(option: PanelOption) -> str | None:
    """The name of the toggle the panel draws beside a number option whose range allows inf
    (Gradual blends, the sizes), so inf is a click, not typed; None for any other option."""
    lim = option.spec.limits
    return f"{option.name}_inf" if lim is not None and lim.off == math.inf and not lim.whole else None


class LegendEntry(bpy.types.PropertyGroup):
    """One training character of the result and its colour in the composition view (blendsynth.palette)."""

    # Blender reads a class's properties from annotations that are calls, which mypy cannot type
    name: bpy.props.StringProperty(name="Character")  # type: ignore[valid-type]  # a Blender property
    colour: bpy.props.FloatVectorProperty(name="Colour", subtype="COLOR", size=3, min=0.0, max=1.0)  # type: ignore[valid-type]  # a Blender property


def set_legend(settings: bpy.types.PropertyGroup, characters: Sequence[str]) -> None:
    """The legend of a result made from ``characters`` (in the composition's column order)."""
    from ...palette import character_colour

    settings.legend.clear()
    for k, name in enumerate(characters):
        entry = settings.legend.add()
        entry.name = name
        entry.colour = [float(c) for c in character_colour(k)]


def _settings_class() -> type:
    annotations = {
        "training_dir": bpy.props.StringProperty(
            name="Training folder", description="A folder of USD characters (every .usd, .usda, .usdc in it)", subtype="DIR_PATH"
        ),
        "training_collection": bpy.props.PointerProperty(
            name="Training collection",
            description="Characters in the scene: each child collection is one character (its meshes), or each mesh object "
            "with shape keys when it has none; used instead of the folder when set",
            type=bpy.types.Collection,
        ),
        # no poll= filter to mesh objects: with one, Blender 4.2 (the bpy module) crashes on exit
        # after the class is unregistered; the operator refuses an object that is not a mesh
        "sculpt": bpy.props.PointerProperty(
            name="Sculpt", description="The mesh object the new character is made for", type=bpy.types.Object
        ),
        "result": bpy.props.PointerProperty(
            name="Result", description="The synthesized character (updated in place by the next Synthesize)", type=bpy.types.Object
        ),
        "legend": bpy.props.CollectionProperty(name="Legend", description="The result's characters and their colours", type=LegendEntry),
    }
    for o in panel_options():
        annotations[o.name] = option_property(o.name, o.default, o.spec)
        toggle = inf_toggle(o)
        if toggle:
            annotations[toggle] = bpy.props.BoolProperty(
                name="inf", description=f"{o.spec.label} at inf, as its tooltip says (instead of typing inf)", default=o.default == math.inf
            )
    return type("BLENDSYNTH_PG_settings", (bpy.types.PropertyGroup,), {"__annotations__": annotations, "__doc__": __doc__})


Settings = _settings_class()


def _value(settings, name: str, default, spec):
    toggle = f"{name}_inf"
    if toggle in settings.bl_rna.properties and getattr(settings, toggle):
        return math.inf
    v = getattr(settings, name)
    if spec.list_of is str:
        return tuple(v.split()) or None
    if isinstance(default, bool) or isinstance(default, int) or spec.choices:
        return v
    if isinstance(default, float):
        return v if math.isinf(v) else float(f"{v:.{FLOAT_DIGITS}g}")
    if spec.usd_type == "asset":
        return bpy.path.abspath(v) if v else None
    return v or default


def options_from_settings(settings: bpy.types.PropertyGroup) -> tuple[SynthOptions, JobOptions]:
    """The job's options from ``scene.blendsynth`` (an InputError names a value out of its range by its label
    in the panel, and any other bad value as on the command line)."""
    values: dict[type, dict[str, Any]] = {SynthOptions: {}, JobOptions: dict(FIXED_IN_BLENDER)}  # each class checks its own
    for o in panel_options():
        values[o.owner][o.name] = _value(settings, o.name, o.default, o.spec)
        bad = refused_value(settings, o)
        if bad:
            raise InputError(bad)
    return SynthOptions(**values[SynthOptions]), JobOptions(**values[JobOptions])


def refused_value(settings: bpy.types.PropertyGroup, option: PanelOption) -> str | None:
    """The line refusing the number ``option`` holds in ``settings`` (one typed between its off value
    and its range: 0.5 for Seam repair, whose range is 0 or 1 and above), named by its label; else None.
    Synthesize refuses it, and the panel shows it in red under the field as soon as it is typed."""
    if option.spec.limits is None:
        return None
    bad = option.spec.limits.check(_value(settings, option.name, option.default, option.spec), plain=True)
    return f"{option.spec.label!r} {bad}" if bad else None  # the panel's name for it (the options' own line names the field)
