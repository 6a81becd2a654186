"""pyblish plugin folder: pyblish.api.register_plugin_path(blendsynth.pyblish.PLUGIN_PATH) discovers the modules here."""
