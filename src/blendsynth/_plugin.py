"""Register blendsynth's codeless USD schemas and its UsdValidation validators (once, at ``import blendsynth``)."""

from __future__ import annotations

import os
import warnings

from .stage.tokens import RECIPE_API


def schema_dir() -> str:
    """Folder holding plugInfo.json and generatedSchema.usda."""
    from importlib.resources import files

    return str(files("blendsynth._schemas"))


def register_schemas() -> bool:
    """Register the plugin; warn (once) if USD's schema registry was already built.

    USD reads plugins when its schema registry first initializes (the first
    stage opened or prim defined); a plugin registered later is silently
    ignored, so blendsynth must be imported before any stage is opened.
    """
    from pxr import Plug, Usd

    Plug.Registry().RegisterPlugins(os.path.join(schema_dir(), "plugInfo.json"))
    ok = Usd.SchemaRegistry().IsAppliedAPISchema(RECIPE_API)
    from .stage.validate import register_validators

    register_validators()
    if not ok:
        warnings.warn(
            "blendsynth's USD schemas could not be registered because USD had already loaded its schemas; "
            "import blendsynth before opening any stage (or add its schemas folder to PXR_PLUGINPATH_NAME)",
            RuntimeWarning,
            stacklevel=3,
        )
    return ok
