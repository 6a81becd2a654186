"""The add-on Blender enables: ``register()`` and ``unregister()``, each the other's exact undoing.

``register`` adds the settings (``bpy.types.Scene.blendsynth``), the operators and the sidebar
panels; ``unregister`` removes them in the reverse order, so enabling, disabling and enabling
again leaves Blender as it was each time. Both are idempotent: a second ``register`` (a script
that enables the add-on Blender enabled already) or a second ``unregister`` does nothing.

In the ``bpy`` module (Blender as a Python module: scripts, farm jobs) ``register`` also has
``unregister`` run at exit: that Blender crashes on exit (rc 139) with the add-on's classes still
registered, after the script's work is done.

Importing this module first makes usd-core's ``pxr`` the one every module of the add-on imports,
not Blender's own older USD (``usd_core``): the modules below import ``pxr``.
"""

from __future__ import annotations

import atexit

import bpy

from .usd_core import use_usd_core

use_usd_core()  # before any module below imports pxr: an ImportError of one line when another USD came first

from . import live, operators, panel  # noqa: E402
from .extension import numpy_refusal  # noqa: E402
from .settings import LegendEntry, Settings  # noqa: E402

#: registered in this order, unregistered in the reverse one (the panels use the operators and settings)
CLASSES: tuple[type[bpy.types.bpy_struct], ...] = (LegendEntry, Settings, *operators.CLASSES, *panel.CLASSES)


def register() -> None:
    import numpy

    refused = numpy_refusal(numpy.__version__)
    if refused:  # Blender's report area shows the line ("Failed to enable add-on")
        raise ImportError(refused)
    for cls in CLASSES:
        if not cls.is_registered:
            bpy.utils.register_class(cls)
    if not hasattr(bpy.types.Scene, "blendsynth"):
        bpy.types.Scene.blendsynth = bpy.props.PointerProperty(type=Settings)
    if live.on_load_pre not in bpy.app.handlers.load_pre:  # opening a file ends live mode on the old one's scenes
        bpy.app.handlers.load_pre.append(live.on_load_pre)
    if not bpy.app.binary_path:  # the bpy module (a script, a farm job): it crashes at exit with Python classes registered
        atexit.unregister(unregister)
        atexit.register(unregister)


def unregister() -> None:
    atexit.unregister(unregister)
    live.disable_all()  # no worker, handler or timer outlives the add-on
    if live.on_load_pre in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.remove(live.on_load_pre)
    if hasattr(bpy.types.Scene, "blendsynth"):
        del bpy.types.Scene.blendsynth
    for cls in reversed(CLASSES):
        if cls.is_registered:
            bpy.utils.unregister_class(cls)
    panel.clear()  # the legend's icons, the sidebar's redraw timer
