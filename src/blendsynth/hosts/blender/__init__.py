"""blendsynth in Blender: the extension (``blendsynth blender-extension``) and its add-on.

- ``extension``: builds the Blender 4.2+ extension zip from this installation (no ``bpy``);
- ``addon``: ``register()`` / ``unregister()``, what the extension's ``__init__`` hands Blender;
  it and the modules it registers (settings, panel, operators) are the only ones that import ``bpy``.

This package's own import touches nothing of Blender's, so the command line can build the zip
on a machine without Blender.
"""
