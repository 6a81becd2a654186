"""blendsynth's applied API schemas, read and written whatever the import order.

USD builds its schema registry once, when the first stage composes a typed
prim. A host (usdview, Houdini, Maya, an AYON/pyblish host) has done that
before any plugin is imported, so registering blendsynth's plugin then is too
late: ``prim.HasAPI`` answers False and ``prim.ApplyAPI`` raises for our schema
names. The files do not depend on the registry, though: an applied API schema
is a token in the prim's ``apiSchemas`` list op, and its properties are
ordinary attributes. So blendsynth reads and writes exactly that, with the
attribute types taken from its own ``generatedSchema.usda`` (opened as a plain
layer, never through the registry). The bytes written are the same as
``ApplyAPI`` + the schema's attributes would give.

A host that wants the schemas *listed* (usdview's property panel, ``HasAPI``
in its own scripts) adds ``blendsynth-plugin-path``'s folder to
``PXR_PLUGINPATH_NAME`` before it starts (see README, "Hosts").
"""

from __future__ import annotations

import functools
import os

from pxr import Sdf, Usd


def schema_dir() -> str:
    """Folder holding plugInfo.json and generatedSchema.usda (what PXR_PLUGINPATH_NAME should name)."""
    from importlib.resources import files

    return str(files("blendsynth._schemas"))


def has_api(prim: Usd.Prim, api: str) -> bool:
    """True when the composed ``apiSchemas`` of ``prim`` list ``api`` (registered or not)."""
    op = prim.GetMetadata("apiSchemas")
    return op is not None and api in op.ApplyOperations([])


def apply_api(prim: Usd.Prim, api: str) -> None:
    """Add ``api`` to the prim's ``apiSchemas`` on the edit target (what ApplyAPI authors)."""
    if not prim.AddAppliedSchema(api):
        raise RuntimeError(f"{prim.GetPath()}: USD could not add {api} to apiSchemas")


@functools.cache
def _properties() -> dict[str, tuple[Sdf.ValueTypeName, Sdf.Variability]]:
    """{attribute name: (type, variability)} of every property of our schemas."""
    layer = Sdf.Layer.OpenAsAnonymous(os.path.join(schema_dir(), "generatedSchema.usda"))
    out = {}
    for cls in layer.rootPrims:
        for attr in cls.attributes:
            out[attr.name] = (attr.typeName, attr.variability)
    return out


def schema_attribute(prim: Usd.Prim, name: str) -> Usd.Attribute:
    """The schema attribute ``name`` on ``prim``, created with the schema's type when missing."""
    attr = prim.GetAttribute(name)
    if attr and attr.GetTypeName():
        return attr
    try:
        type_name, variability = _properties()[name]
    except KeyError:
        raise KeyError(f"{name} is not a property of blendsynth's schemas") from None
    return prim.CreateAttribute(name, type_name, False, variability)


def register_schemas() -> bool:
    """Register the plugin; True when USD lists the schemas.

    USD reads plugins when its schema registry first initializes (the first stage that
    composes a typed prim); a plugin registered later is ignored. That is what a host
    (usdview, a DCC) has always done before it imports blendsynth, and it costs nothing:
    blendsynth reads and writes its schemas without the registry (above), the same bytes
    either way. Only the listing (``HasAPI``, usdview's property panel) needs the plugin path.
    """
    from pxr import Plug

    from .tokens import RECIPE_API

    Plug.Registry().RegisterPlugins(os.path.join(schema_dir(), "plugInfo.json"))
    return Usd.SchemaRegistry().IsAppliedAPISchema(RECIPE_API)
