"""Register blendsynth's codeless USD schemas and its UsdValidation validators (once, at ``import blendsynth``)."""

from __future__ import annotations

import os

from .stage.schema import schema_dir
from .stage.tokens import RECIPE_API


def register_schemas() -> bool:
    """Register the plugin; True when USD lists blendsynth's schemas.

    USD reads plugins when its schema registry first initializes (the first
    stage that composes a typed prim); a plugin registered later is ignored.
    That is what a host (usdview, a DCC) has always done before it imports
    blendsynth, and it costs nothing: blendsynth reads and writes its schemas
    without the registry (``stage.schema``), the same bytes either way. Only
    the listing (``HasAPI``, usdview's property panel) needs the plugin path.
    """
    from pxr import Plug, Usd

    Plug.Registry().RegisterPlugins(os.path.join(schema_dir(), "plugInfo.json"))
    ok = Usd.SchemaRegistry().IsAppliedAPISchema(RECIPE_API)
    from .stage.validate import register_validators

    register_validators()
    return ok
