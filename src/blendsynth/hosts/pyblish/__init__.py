"""pyblish plugins for blendsynth recipes (the ``blendsynth[pyblish]`` extra).

    import pyblish.util, blendsynth.hosts.pyblish
    blendsynth.hosts.pyblish.register()
    context = pyblish.api.Context()
    context.data["currentFile"] = "shots/sq010/recipes.usda"   # the host's file, pyblish's convention
    pyblish.util.publish(context)

or let pyblish discover them: ``pyblish.api.register_plugin_path(blendsynth.hosts.pyblish.PLUGIN_PATH)``
(or add that folder to ``PYBLISHPLUGINPATH``).

The plugins (``plugins/blendsynth_recipes.py``) run the steps of
``blendsynth.job.publish``: a ContextPlugin collects every recipe prim of the
stage as an instance of family ``blendsynth.recipe``; InstancePlugins
validate it (blendsynth's checks and the output path), extract it into a
staging folder and integrate it by atomic rename. pyblish stops after a
failed validation, so nothing is extracted for a broken recipe; its records
say why.
"""

from __future__ import annotations

import os

PLUGIN_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "plugins")


def plugin_classes() -> list[type]:
    """The plugin classes, in publishing order (MissingExtraError without pyblish-base)."""
    from ...extras import require_extra

    require_extra("pyblish", "blendsynth.hosts.pyblish")
    from .plugins.blendsynth_recipes import PLUGINS

    return list(PLUGINS)


def register() -> None:
    """Register blendsynth's plugins with pyblish (idempotent)."""
    plugins = plugin_classes()
    import pyblish.api

    for plugin in plugins:
        pyblish.api.register_plugin(plugin)


def deregister() -> None:
    plugins = plugin_classes()
    import pyblish.api

    for plugin in plugins:
        pyblish.api.deregister_plugin(plugin)
